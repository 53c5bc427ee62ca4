// SPDX-License-Identifier: BSD-3-Clause
// unpickle() and unpickleDataset(): a whitelist of opcodes and globals, nothing executed.
#include <cstring>
#include <limits>
#include <map>
#include <unordered_map>
#include <unordered_set>

#include <pcl_hfl/exceptions.h>

#include "io/pickle.h"
#include "io/pickle_format.h"
#include "io/reader_guard.h"

namespace pcl_hfl {
namespace io {

namespace {

using namespace pickle_format;

class Unpickler {
 public:
  Unpickler(const char* data, size_t size, const StorageLoader& loader, std::string where, Profile profile)
      : data_(data), size_(size), loader_(loader), where_(std::move(where)), profile_(profile) {}

  ~Unpickler() {
    // Emptying every container breaks cycles and deep chains a hostile file may have built; what the result
    // references was validated (acyclic, shallow) and is kept by releaseResult().
    for (PickleValue& c : created_) {
      if (kept_.count(c.containerId())) continue;
      if (c.kind() == PickleValue::Kind::Dict)
        c.toDict().clear();
      else if (c.isObject())
        c.toObject().clear();
      else
        c.toList().clear();
    }
  }

  PickleValue load() {
    while (true) {
      const uint8_t op = readByte();
      if (op == '.') break;
      dispatch(op);
    }
    if (stack_.size() != 1 || !marks_.empty()) fail("STOP with " + std::to_string(stack_.size()) + " values on the stack");
    PickleValue result = stack_.back();
    validate(result);
    return result;
  }

 private:
  [[noreturn]] void fail(const std::string& why) const {
    throw FormatError("'" + where_ + "': pickle " + why + " (at byte " + std::to_string(pos_) + ")");
  }

  const char* read(size_t n) {
    if (n > size_ - pos_) fail("truncated");
    const char* p = data_ + pos_;
    pos_ += n;
    return p;
  }
  uint8_t readByte() { return static_cast<uint8_t>(*read(1)); }
  uint64_t readLE(size_t n) {
    const char* p = read(n);
    uint64_t v = 0;
    for (size_t i = 0; i < n; ++i) v |= static_cast<uint64_t>(static_cast<uint8_t>(p[i])) << (8 * i);
    return v;
  }
  std::string readLine() {
    const void* end = std::memchr(data_ + pos_, '\n', size_ - pos_);
    if (!end) fail("truncated");
    const size_t n = static_cast<size_t>(static_cast<const char*>(end) - (data_ + pos_));
    std::string line(data_ + pos_, n);
    pos_ += n + 1;
    return line;
  }

  PickleValue pop() {
    if (stack_.size() <= (marks_.empty() ? 0 : marks_.back())) fail("stack underflow");
    PickleValue v = std::move(stack_.back());
    stack_.pop_back();
    return v;
  }
  PickleValue& top() {
    if (stack_.size() <= (marks_.empty() ? 0 : marks_.back())) fail("stack underflow");
    return stack_.back();
  }
  std::vector<PickleValue> popToMark() {
    if (marks_.empty()) fail("has no MARK");
    std::vector<PickleValue> items(std::make_move_iterator(stack_.begin() + marks_.back()),
                                   std::make_move_iterator(stack_.end()));
    stack_.resize(marks_.back());
    marks_.pop_back();
    return items;
  }
  void push(PickleValue v) {
    if (v.containerId()) created_.push_back(v);
    stack_.push_back(std::move(v));
  }
  void pushTuple(std::vector<PickleValue> items) { push(PickleValue::tuple(std::move(items))); }

  void memoPut(uint64_t index) { memo_[index] = top(); }
  void memoGet(uint64_t index) {
    const auto it = memo_.find(index);
    if (it == memo_.end()) fail("refers to unknown memo entry " + std::to_string(index));
    stack_.push_back(it->second);
  }

  void setItems(PickleDict& dict, std::vector<PickleValue>& kv) {
    if (kv.size() % 2) fail("SETITEMS with an odd number of values");
    for (size_t i = 0; i < kv.size(); i += 2) dict.set(std::move(kv[i]), std::move(kv[i + 1]));
  }

  void dispatch(uint8_t op) {
    switch (op) {
      case 0x80: {  // PROTO
        const uint8_t proto = readByte();
        if (proto < 2 || proto > 5) fail("protocol " + std::to_string(proto) + " is unsupported");
        break;
      }
      case 0x95: read(8); break;  // FRAME: framing is irrelevant once the whole pickle is in memory
      case '(': marks_.push_back(stack_.size()); break;
      case '}': push(PickleValue::dict()); break;
      case ']': push(PickleValue::list()); break;
      case ')': pushTuple({}); break;
      case 't': pushTuple(popToMark()); break;
      case 0x85: {
        PickleValue a = pop();
        pushTuple({a});
        break;
      }
      case 0x86: {
        PickleValue b = pop(), a = pop();
        pushTuple({a, b});
        break;
      }
      case 0x87: {
        PickleValue c = pop(), b = pop(), a = pop();
        pushTuple({a, b, c});
        break;
      }
      case 'X': push(readString(readLE(4))); break;     // BINUNICODE
      case 'C': push(PickleValue::bytes(readString(readByte()))); break;  // SHORT_BINBYTES
      case 'B': push(PickleValue::bytes(readString(readLE(4)))); break;   // BINBYTES
      case 0x8e: push(PickleValue::bytes(readString(readLE(8)))); break;  // BINBYTES8
      case 0x96: push(PickleValue::bytes(readString(readLE(8)))); break;  // BYTEARRAY8: a mutable copy is the same here
      case 0x8c: push(readString(readByte())); break;   // SHORT_BINUNICODE
      case 0x8d: push(readString(readLE(8))); break;    // BINUNICODE8
      case 'J': push(static_cast<int64_t>(static_cast<int32_t>(readLE(4)))); break;  // BININT
      case 'K': push(static_cast<int64_t>(readByte())); break;            // BININT1
      case 'M': push(static_cast<int64_t>(readLE(2))); break;             // BININT2
      case 0x8a: {                                                        // LONG1: little-endian two's complement
        const uint8_t n = readByte();
        if (n > 8) fail("integer wider than 64 bits");
        uint64_t v = readLE(n);
        if (n > 0 && n < 8 && (v >> (8 * n - 1)) & 1) v |= ~uint64_t(0) << (8 * n);
        push(static_cast<int64_t>(v));
        break;
      }
      case 'G': {  // BINFLOAT: big-endian IEEE double
        const char* p = read(8);
        uint64_t bits = 0;
        for (int i = 0; i < 8; ++i) bits = (bits << 8) | static_cast<uint8_t>(p[i]);
        double d;
        std::memcpy(&d, &bits, 8);
        push(d);
        break;
      }
      case 0x88: push(true); break;
      case 0x89: push(false); break;
      case 'N': push(PickleValue()); break;
      case 'q': memoPut(readByte()); break;
      case 'r': memoPut(readLE(4)); break;
      case 0x94: memoPut(memo_.size()); break;  // MEMOIZE
      case 'h': memoGet(readByte()); break;
      case 'j': memoGet(readLE(4)); break;
      case 's': {
        PickleValue value = pop(), key = pop();
        std::vector<PickleValue> kv{key, value};
        setItems(dictOf(top(), "SETITEM"), kv);
        break;
      }
      case 'u': {
        std::vector<PickleValue> kv = popToMark();
        setItems(dictOf(top(), "SETITEMS"), kv);
        break;
      }
      case 'a': {
        PickleValue v = pop();
        listOf(top(), "APPEND").push_back(std::move(v));
        break;
      }
      case 'e': {
        std::vector<PickleValue> items = popToMark();
        auto& list = listOf(top(), "APPENDS");
        for (auto& v : items) list.push_back(std::move(v));
        break;
      }
      case 'c': {  // GLOBAL
        const std::string module = readLine();
        const std::string name = readLine();
        pushGlobal(module + "." + name);
        break;
      }
      case 0x93: {  // STACK_GLOBAL
        PickleValue name = pop(), module = pop();
        if (!name.isString() || !module.isString()) fail("STACK_GLOBAL without module/name strings");
        pushGlobal(module.toString() + "." + name.toString());
        break;
      }
      case 'R': reduce(); break;
      case 0x81: newObject(); break;  // NEWOBJ
      case 'b': build(); break;
      case 'Q': persistentLoad(); break;
      default: {
        char hex[8];
        std::snprintf(hex, sizeof hex, "0x%02x", op);
        fail(std::string("opcode ") + hex + " is not supported");
      }
    }
  }

  std::string readString(uint64_t n) {
    if (n > size_) fail("truncated");
    return std::string(read(n), n);
  }

  std::vector<PickleValue>& listOf(PickleValue& v, const char* op) {
    if (v.kind() != PickleValue::Kind::List) fail(std::string(op) + " on a " + PickleValue::kindName(v.kind()));
    return v.toList();
  }
  PickleDict& dictOf(PickleValue& v, const char* op) {
    if (!v.isDict()) fail(std::string(op) + " on a " + PickleValue::kindName(v.kind()));
    return v.toDict();
  }

  void pushGlobal(const std::string& name) {
    if (!isWhitelistedGlobal(name, profile_)) fail("uses forbidden global '" + clipped(name) + "'");
    push(PickleValue::global(name));
  }

  // ('storage', torch.XStorage, key, location, numel): every key is read once, later ids share the storage.
  void persistentLoad() {
    if (!loader_) fail("refers to a tensor storage outside the pickle");
    const PickleValue pid = pop();
    if (pid.kind() != PickleValue::Kind::Tuple) fail("persistent id is not a tuple");
    const auto& f = pid.toList();
    if (f.size() != 5 || !f[0].isString() || f[0].toString() != "storage" ||
        f[1].kind() != PickleValue::Kind::Global || !f[2].isString() || !f[4].isInt())
      fail("persistent id is not a tensor storage");
    const auto type = storageTypes().find(f[1].toGlobal());
    if (type == storageTypes().end()) fail("persistent id names '" + clipped(f[1].toGlobal()) + "', not a storage type");
    const std::string& key = f[2].toString();
    const int64_t numel = f[4].toInt();
    if (numel < 0) fail("storage '" + clipped(key) + "' has a negative size");
    auto it = storages_.find(key);
    if (it == storages_.end()) {
      it = storages_.emplace(key, loader_(key, type->second, numel)).first;
    } else if (it->second->dtype != type->second || it->second->numel() != numel) {
      fail("storage '" + clipped(key) + "' is used with two different types or sizes");
    }
    push(PickleValue::storage(it->second));
  }

  void reduce() {
    const PickleValue args = pop();
    const PickleValue callable = pop();
    if (callable.kind() != PickleValue::Kind::Global || args.kind() != PickleValue::Kind::Tuple)
      fail("REDUCE without a class and an argument tuple");
    const std::string& name = callable.toGlobal();
    const auto& a = args.toList();
    if (name == kNumpyDtype) {
      // numpy.dtype(code, align=False, copy=True); the byte order comes with the BUILD that follows.
      if (a.size() != 3 || !a[0].isString() || !numpyTypes().count(a[0].toString()))
        fail("numpy.dtype of an unsupported type" + (a.empty() || !a[0].isString() ? "" : " '" + clipped(a[0].toString()) + "'"));
      PickleValue dtype = PickleValue::object(kNumpyDtype);
      dtype.toObject().set("code", a[0]);
      push(dtype);
    } else if (isNumpyFrombuffer(name)) {
      push(numpyArray(a));
    } else if (isNumpyScalar(name)) {
      push(numpyScalar(a));
    } else if (name == kOrderedDict) {
      if (!a.empty()) fail("OrderedDict with constructor arguments");
      push(PickleValue::dict(true));
    } else if (name == kRebuildTensor) {
      push(rebuildTensor(a));
    } else if (name == kRebuildParameter) {
      // (data, requires_grad, backward_hooks): a Parameter is its data here.
      if (a.size() != 3 || !a[0].isArray()) fail("_rebuild_parameter with unexpected arguments");
      push(a[0]);
    } else {
      fail("cannot call '" + clipped(name) + "'");
    }
  }

  // (storage, storage_offset, size, stride, requires_grad, backward_hooks[, metadata])
  PickleValue rebuildTensor(const std::vector<PickleValue>& a) {
    if ((a.size() != 6 && a.size() != 7) || a[0].kind() != PickleValue::Kind::Storage || !a[1].isInt() ||
        a[2].kind() != PickleValue::Kind::Tuple || a[3].kind() != PickleValue::Kind::Tuple)
      fail("_rebuild_tensor_v2 with unexpected arguments");
    const std::shared_ptr<ArrayStorage>& storage = a[0].toStorage();
    const int64_t offset = a[1].toInt();
    std::vector<int64_t> sizes, strides;
    for (const auto& v : a[2].toList()) sizes.push_back(intOf(v));
    for (const auto& v : a[3].toList()) strides.push_back(intOf(v));
    if (sizes.size() != strides.size()) fail("tensor with " + std::to_string(sizes.size()) + " sizes but " +
                                             std::to_string(strides.size()) + " strides");
    // Every element the view can address must lie inside the storage.
    bool empty = false;
    int64_t last = offset;
    bool overflow = offset < 0;
    for (size_t d = 0; d < sizes.size(); ++d) {
      if (sizes[d] < 0 || strides[d] < 0) overflow = true;
      if (sizes[d] == 0) empty = true;
      int64_t span = 0;
      if (sizes[d] > 0) overflow |= __builtin_mul_overflow(sizes[d] - 1, strides[d], &span);
      overflow |= __builtin_add_overflow(last, span, &last);
    }
    if (overflow || (empty ? offset > storage->numel() : last >= storage->numel()))
      fail("tensor view exceeds its storage of " + std::to_string(storage->numel()) + " elements");
    NdArray array;
    array.storage = storage;
    array.shape = std::move(sizes);
    array.strides = std::move(strides);
    array.offset = offset;
    return PickleValue(std::move(array));
  }

  int64_t intOf(const PickleValue& v) {
    if (!v.isInt()) fail("tensor size/stride is not an integer");
    return v.toInt();
  }

  // cls.__new__(cls): only the dataset classes, with no arguments; BUILD then sets the attributes.
  void newObject() {
    const PickleValue args = pop();
    const PickleValue cls = pop();
    if (cls.kind() != PickleValue::Kind::Global || cls.toGlobal() != kTrainingTuple)
      fail("NEWOBJ of '" + (cls.kind() == PickleValue::Kind::Global ? clipped(cls.toGlobal()) : std::string("?")) + "'");
    if (args.kind() != PickleValue::Kind::Tuple || !args.toList().empty()) fail("NEWOBJ with constructor arguments");
    push(PickleValue::object(cls.toGlobal()));
  }

  ScalarType dtypeOf(const PickleValue& v) {
    if (!v.isObject() || v.toObject().class_name != kNumpyDtype) fail("numpy data without a numpy.dtype");
    const PickleDict& d = v.toObject();
    if (const PickleValue* order = d.find("byteorder"))
      if (order->toString() == ">") fail("big-endian numpy data is unsupported");
    return numpyTypes().at(d.find("code")->toString());
  }

  // _frombuffer(buffer, dtype, shape, order)
  PickleValue numpyArray(const std::vector<PickleValue>& a) {
    if (a.size() != 4 || a[0].kind() != PickleValue::Kind::Bytes || a[2].kind() != PickleValue::Kind::Tuple ||
        !a[3].isString() || (a[3].toString() != "C" && a[3].toString() != "F"))
      fail("numpy _frombuffer with unexpected arguments");
    const ScalarType type = dtypeOf(a[1]);
    std::vector<int64_t> shape;
    int64_t numel = 1;
    for (const auto& v : a[2].toList()) {
      const int64_t n = intOf(v);
      if (n < 0 || __builtin_mul_overflow(numel, n, &numel)) fail("numpy array with a bad shape");
      shape.push_back(n);
    }
    const std::string& bytes = a[0].toBytes();
    if (static_cast<uint64_t>(numel) * elementSize(type) != bytes.size())
      fail("numpy array of " + std::to_string(numel) + " elements over " + std::to_string(bytes.size()) + " bytes");
    NdArray array = NdArray::fromBytes(type, shape, bytes.data(), bytes.size());
    if (a[3].toString() == "F") {  // column-major: the first index varies fastest
      int64_t stride = 1;
      for (size_t d = 0; d < shape.size(); ++d) {
        array.strides[d] = stride;
        stride *= shape[d];
      }
    }
    return PickleValue(std::move(array));
  }

  // scalar(dtype, bytes): one element, as the plain value Python code uses it as.
  PickleValue numpyScalar(const std::vector<PickleValue>& a) {
    if (a.size() != 2 || a[1].kind() != PickleValue::Kind::Bytes) fail("numpy scalar with unexpected arguments");
    const ScalarType type = dtypeOf(a[0]);
    const std::string& b = a[1].toBytes();
    if (b.size() != elementSize(type)) fail("numpy scalar of " + std::to_string(b.size()) + " bytes");
    auto as = [&b](auto v) {
      std::memcpy(&v, b.data(), sizeof v);
      return v;
    };
    switch (type) {
      case ScalarType::kFloat64: return as(double());
      case ScalarType::kFloat32: return static_cast<double>(as(float()));
      case ScalarType::kInt64: return as(int64_t());
      case ScalarType::kInt32: return static_cast<int64_t>(as(int32_t()));
      case ScalarType::kInt16: return static_cast<int64_t>(as(int16_t()));
      case ScalarType::kInt8: return static_cast<int64_t>(as(int8_t()));
      case ScalarType::kUInt8: return static_cast<int64_t>(as(uint8_t()));
      case ScalarType::kBool: return as(uint8_t()) != 0;
      default: fail(std::string("numpy scalar of type ") + toString(type) + " is unsupported");
    }
  }

  // numpy.dtype state: (version, byteorder, subarray, names, fields, elsize, alignment, flags[, metadata]).
  void buildDtype(PickleDict& dtype, const PickleValue& state) {
    if (state.kind() != PickleValue::Kind::Tuple) fail("numpy.dtype state is not a tuple");
    const auto& f = state.toList();
    if (f.size() < 5 || !f[1].isString() || !f[2].isNone() || !f[3].isNone() || !f[4].isNone())
      fail("numpy.dtype state of a structured or sub-array type");
    const std::string& order = f[1].toString();
    if (order != "<" && order != "|" && order != "=" && order != ">") fail("numpy.dtype byte order '" + clipped(order) + "'");
    dtype.set("byteorder", f[1]);
  }

  void build() {
    const PickleValue state = pop();
    PickleValue& inst = top();
    if (inst.isObject()) {
      PickleDict& object = inst.toObject();
      if (object.class_name == kNumpyDtype) return buildDtype(object, state);
      if (!state.isDict()) fail("BUILD of a " + clipped(object.class_name) + " without a state dict");
      for (const auto& item : state.toDict().items()) {
        if (!item.first.isString()) fail("BUILD with a non-string attribute name");
        object.set(item.first, item.second);
      }
      return;
    }
    // Only torch's OrderedDict carries instance attributes (a state dict's _metadata); a plain dict cannot.
    if (profile_ != Profile::kTorch || !inst.isDict() || !state.isDict())
      fail("BUILD on a " + std::string(PickleValue::kindName(inst.kind())));
    for (const auto& item : state.toDict().items()) {
      if (!item.first.isString()) fail("BUILD with a non-string attribute name");
      inst.toDict().attributes.emplace_back(item.first.toString(), item.second);
    }
  }

  // The result must be a tree of plain values no deeper than kMaxDepth (shared sub-values are fine).
  void validate(const PickleValue& root) {
    std::unordered_map<const void*, int> state;  // 1: on the current path, 2: done
    struct Frame {
      std::vector<const PickleValue*> children;
      size_t next = 0;
      const void* id;
    };
    std::vector<Frame> path;
    auto enter = [&](const PickleValue& v) {
      const auto k = v.kind();
      if (k == PickleValue::Kind::Global) fail("result holds the bare global '" + clipped(v.toGlobal()) + "'");
      if (k == PickleValue::Kind::Storage) fail("result holds a bare storage");
      const void* id = v.containerId();
      if (!id) return;
      const int s = state[id];
      if (s == 1) fail("result is cyclic");
      if (s == 2) return;
      if (static_cast<int>(path.size()) >= kMaxDepth) fail("nesting deeper than " + std::to_string(kMaxDepth));
      state[id] = 1;
      Frame f{{}, 0, id};
      if (v.isDict()) {
        for (const auto& item : v.toDict().items()) f.children.push_back(&item.second);
        for (const auto& attr : v.toDict().attributes) f.children.push_back(&attr.second);
      } else if (v.isObject()) {
        for (const auto& item : v.toObject().items()) f.children.push_back(&item.second);
      } else {
        for (const auto& item : v.toList()) f.children.push_back(&item);
      }
      path.push_back(std::move(f));
    };
    enter(root);
    while (!path.empty()) {
      Frame& f = path.back();
      if (f.next < f.children.size()) {
        enter(*f.children[f.next++]);
      } else {
        state[f.id] = 2;
        path.pop_back();
      }
    }
    for (const auto& entry : state) kept_.insert(entry.first);
  }

  const char* data_;
  size_t size_;
  const StorageLoader& loader_;
  std::string where_;
  Profile profile_;
  size_t pos_ = 0;
  std::vector<PickleValue> stack_;
  std::vector<size_t> marks_;
  std::unordered_map<uint64_t, PickleValue> memo_;
  std::map<std::string, std::shared_ptr<ArrayStorage>> storages_;
  std::vector<PickleValue> created_;
  std::unordered_set<const void*> kept_;
};

}  // namespace

PickleValue unpickle(const char* data, std::size_t size, const std::string& where, const StorageLoader& storages) {
  Unpickler unpickler(data, size, storages, where, Profile::kTorch);
  return unpickler.load();
}

PickleValue unpickleDataset(const char* data, std::size_t size, const std::string& where) {
  const StorageLoader no_storages;  // dataset pickles hold their data in band
  Unpickler unpickler(data, size, no_storages, where, Profile::kDataset);
  return unpickler.load();
}

}  // namespace io
}  // namespace pcl_hfl
