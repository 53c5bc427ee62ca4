// SPDX-License-Identifier: BSD-3-Clause
// pickle() and pickleDataset(): torch.save's and the dataset generators' encodings.
#include <cstring>
#include <limits>
#include <unordered_map>

#include <pcl_hfl/exceptions.h>

#include "io/pickle.h"
#include "io/pickle_format.h"

namespace pcl_hfl {
namespace io {

namespace {

using namespace pickle_format;

class Pickler {
 public:
  explicit Pickler(Profile profile) : profile_(profile) {}

  std::string pickle(const PickleValue& v) {
    // PROTO 2 is what torch.save uses; the dataset generators dump with pickle.HIGHEST_PROTOCOL (5).
    out_ = profile_ == Profile::kTorch ? "\x80\x02" : "\x80\x05";
    write(v, 0);
    out_ += '.';
    return out_;
  }
  const std::vector<std::shared_ptr<ArrayStorage>>& storages() const { return storages_; }

 private:
  void op(char c) { out_ += c; }
  void le(uint64_t v, int n) {
    for (int i = 0; i < n; ++i) out_ += static_cast<char>((v >> (8 * i)) & 0xff);
  }
  void global(const std::string& module, const std::string& name) { out_ += "c" + module + "\n" + name + "\n"; }
  void writeInt(int64_t i) {
    if (i >= 0 && i < 256) {
      op('K');
      le(static_cast<uint64_t>(i), 1);
    } else if (i >= 0 && i < 65536) {
      op('M');
      le(static_cast<uint64_t>(i), 2);
    } else if (i >= std::numeric_limits<int32_t>::min() && i <= std::numeric_limits<int32_t>::max()) {
      op('J');
      le(static_cast<uint64_t>(static_cast<int64_t>(i)), 4);
    } else {
      op('\x8a');
      le(8, 1);
      le(static_cast<uint64_t>(i), 8);
    }
  }
  void writeString(const std::string& s) {
    op('X');
    le(s.size(), 4);
    out_ += s;
  }
  void writeBytes(const std::string& b) {
    if (b.size() < 256) {
      op('C');
      le(b.size(), 1);
    } else {
      op('\x8e');
      le(b.size(), 8);
    }
    out_ += b;
  }
  void requireDataset(const char* what) {
    if (profile_ != Profile::kDataset) throw InvalidInputError(std::string("a torch pickle cannot hold ") + what);
  }
  void requireTorch(const char* what) {
    if (profile_ != Profile::kTorch) throw InvalidInputError(std::string("a dataset pickle cannot hold ") + what);
  }
  void writeTuple(const std::vector<PickleValue>& items, int depth) {
    if (items.empty()) return op(')');
    if (items.size() > 3) op('(');
    for (const auto& v : items) write(v, depth + 1);
    op(items.size() == 1 ? '\x85' : items.size() == 2 ? '\x86' : items.size() == 3 ? '\x87' : 't');
  }
  void writeEmptyOrderedDict() {
    global("collections", "OrderedDict");
    op(')');
    op('R');
  }

  void write(const PickleValue& v, int depth) {
    if (depth > kMaxDepth) throw InvalidInputError("cannot pickle: nesting deeper than 100 or cyclic");
    switch (v.kind()) {
      case PickleValue::Kind::None: return op('N');
      case PickleValue::Kind::Bool: return op(v.toBool() ? '\x88' : '\x89');
      case PickleValue::Kind::Int: return writeInt(v.toInt());
      case PickleValue::Kind::Double: {
        const double d = v.toDouble();
        uint64_t bits;
        std::memcpy(&bits, &d, 8);
        op('G');
        for (int i = 7; i >= 0; --i) out_ += static_cast<char>((bits >> (8 * i)) & 0xff);
        return;
      }
      case PickleValue::Kind::String: return writeString(v.toString());
      case PickleValue::Kind::Bytes:
        requireDataset("bytes");
        return writeBytes(v.toBytes());
      case PickleValue::Kind::Array:
        return profile_ == Profile::kTorch ? writeArray(v.toArray()) : writeNumpyArray(v.toArray());
      case PickleValue::Kind::Object: {
        requireDataset("objects");
        const PickleDict& o = v.toObject();
        const auto dot = o.class_name.rfind('.');
        if (dot == std::string::npos) throw InvalidInputError("object class '" + o.class_name + "' has no module");
        global(o.class_name.substr(0, dot), o.class_name.substr(dot + 1));
        op(')');
        op('\x81');  // NEWOBJ: cls.__new__(cls), as pickle does for plain classes
        op('}');
        if (o.size()) {
          op('(');
          for (const auto& item : o.items()) {
            write(item.first, depth + 1);
            write(item.second, depth + 1);
          }
          op('u');
        }
        return op('b');
      }
      case PickleValue::Kind::Tuple: return writeTuple(v.toList(), depth);
      case PickleValue::Kind::List:
        op(']');
        if (v.toList().empty()) return;
        op('(');
        for (const auto& item : v.toList()) write(item, depth + 1);
        return op('e');
      case PickleValue::Kind::Dict: {
        const PickleDict& d = v.toDict();
        if (d.ordered || !d.attributes.empty()) requireTorch("an OrderedDict or dict attributes");
        if (d.ordered)
          writeEmptyOrderedDict();
        else
          op('}');
        if (d.size()) {
          op('(');
          for (const auto& item : d.items()) {
            write(item.first, depth + 1);
            write(item.second, depth + 1);
          }
          op('u');
        }
        if (!d.attributes.empty()) {  // BUILD restores them as instance attributes, as torch's _metadata
          op('}');
          op('(');
          for (const auto& attr : d.attributes) {
            writeString(attr.first);
            write(attr.second, depth + 1);
          }
          op('u');
          op('b');
        }
        return;
      }
      case PickleValue::Kind::Global:
      case PickleValue::Kind::Storage:
        throw InvalidInputError(std::string("cannot pickle a ") + PickleValue::kindName(v.kind()));
    }
  }

  // torch._utils._rebuild_tensor_v2(('storage', torch.XStorage, key, 'cpu', numel), offset, size, stride, False,
  // OrderedDict()), exactly what torch.save emits for a CPU tensor.
  void writeArray(const NdArray& a) {
    if (!a.storage) throw InvalidInputError("cannot pickle an array without storage");
    const std::string type = storageTypeName(a.dtype());
    auto it = storage_keys_.find(a.storage.get());
    if (it == storage_keys_.end()) {
      it = storage_keys_.emplace(a.storage.get(), storages_.size()).first;
      storages_.push_back(a.storage);
    }
    const int64_t numel = a.storage->numel();

    global("torch._utils", "_rebuild_tensor_v2");
    op('(');
    op('(');
    writeString("storage");
    global("torch", type.substr(type.find('.') + 1));
    writeString(std::to_string(it->second));
    writeString("cpu");
    writeInt(numel);
    op('t');
    op('Q');
    writeInt(a.offset);
    std::vector<PickleValue> sizes, strides;
    for (int64_t s : a.shape) sizes.emplace_back(s);
    for (int64_t s : a.strides) strides.emplace_back(s);
    writeTuple(sizes, 0);
    writeTuple(strides, 0);
    op('\x89');
    writeEmptyOrderedDict();
    op('t');
    op('R');
  }

  // numpy.dtype(code, False, True) with the state numpy writes for a plain little-endian (or 1-byte) type.
  void writeNumpyDtype(ScalarType type) {
    global("numpy", "dtype");
    writeString(numpyTypeCode(type));
    op('\x89');
    op('\x88');
    op('\x87');
    op('R');
    op('(');
    writeInt(3);
    writeString(elementSize(type) == 1 ? "|" : "<");
    op('N');
    op('N');
    op('N');
    writeInt(-1);
    writeInt(-1);
    writeInt(0);
    op('t');
    op('b');
  }

  // numpy.core.numeric._frombuffer(bytearray, dtype, shape, 'C'): numpy's own protocol-5 reduction, in band.
  void writeNumpyArray(const NdArray& a) {
    if (!a.storage) throw InvalidInputError("cannot pickle an array without storage");
    int64_t expected = 1;
    for (size_t d = a.shape.size(); d-- > 0;) {
      if (a.shape[d] != 1 && a.strides[d] != expected) throw InvalidInputError("cannot pickle a non-contiguous array");
      expected *= a.shape[d];
    }
    const size_t nbytes = static_cast<size_t>(a.numel()) * elementSize(a.dtype());
    const size_t begin = static_cast<size_t>(a.offset) * elementSize(a.dtype());
    if (begin + nbytes > a.storage->nbytes) throw InvalidInputError("array view exceeds its storage");
    global("numpy.core.numeric", "_frombuffer");
    op('(');
    op('\x96');  // BYTEARRAY8
    le(nbytes, 8);
    out_.append(a.storage->data + begin, nbytes);
    writeNumpyDtype(a.dtype());
    std::vector<PickleValue> shape(a.shape.begin(), a.shape.end());
    writeTuple(shape, 0);
    writeString("C");
    op('t');
    op('R');
  }

  Profile profile_;
  std::string out_;
  std::vector<std::shared_ptr<ArrayStorage>> storages_;  // in key order
  std::unordered_map<const void*, size_t> storage_keys_;
};

}  // namespace

std::string pickleDataset(const PickleValue& value) { return Pickler(Profile::kDataset).pickle(value); }

std::string pickle(const PickleValue& value, std::vector<std::shared_ptr<ArrayStorage>>* storages) {
  Pickler pickler(Profile::kTorch);
  std::string out = pickler.pickle(value);
  if (storages) *storages = pickler.storages();
  return out;
}

}  // namespace io
}  // namespace pcl_hfl
