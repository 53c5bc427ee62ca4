// SPDX-License-Identifier: BSD-3-Clause
#include "io/pickle.h"

#include <algorithm>
#include <cstring>
#include <functional>
#include <limits>
#include <map>
#include <unordered_set>

#include <pcl_hfl/exceptions.h>

#include "io/reader_guard.h"

namespace pcl_hfl {
namespace io {

namespace {

// Deeper nesting than any checkpoint needs; bounds recursion when writing and when destroying loaded values.
constexpr int kMaxDepth = 100;

const std::string kOrderedDict = "collections.OrderedDict";
const std::string kRebuildTensor = "torch._utils._rebuild_tensor_v2";
const std::string kRebuildParameter = "torch._utils._rebuild_parameter";

// The typed storage classes torch.save names in persistent ids.
const std::map<std::string, ScalarType>& storageTypes() {
  static const std::map<std::string, ScalarType> types = {
      {"torch.FloatStorage", ScalarType::kFloat32},   {"torch.DoubleStorage", ScalarType::kFloat64},
      {"torch.HalfStorage", ScalarType::kFloat16},    {"torch.BFloat16Storage", ScalarType::kBFloat16},
      {"torch.LongStorage", ScalarType::kInt64},      {"torch.IntStorage", ScalarType::kInt32},
      {"torch.ShortStorage", ScalarType::kInt16},     {"torch.CharStorage", ScalarType::kInt8},
      {"torch.ByteStorage", ScalarType::kUInt8},      {"torch.BoolStorage", ScalarType::kBool}};
  return types;
}

std::string storageTypeName(ScalarType dtype) {
  for (const auto& entry : storageTypes())
    if (entry.second == dtype) return entry.first;
  throw InvalidInputError(std::string("cannot save arrays of type ") + toString(dtype));
}

// Which globals a file may name: torch checkpoints and dataset pickles never share one.
enum class Profile { kTorch, kDataset };

const std::string kTrainingTuple = "datasets.base_datasets.TrainingTuple";
const std::string kNumpyDtype = "numpy.dtype";
// numpy >= 2 moved numpy.core to numpy._core; pickles name whichever module made them.
bool isNumpyFrombuffer(const std::string& name) {
  return name == "numpy.core.numeric._frombuffer" || name == "numpy._core.numeric._frombuffer";
}
bool isNumpyScalar(const std::string& name) {
  return name == "numpy.core.multiarray.scalar" || name == "numpy._core.multiarray.scalar";
}

// numpy dtype codes (as numpy.dtype's reduce spells them) of the element types an NdArray holds.
const std::map<std::string, ScalarType>& numpyTypes() {
  static const std::map<std::string, ScalarType> types = {
      {"f8", ScalarType::kFloat64}, {"f4", ScalarType::kFloat32}, {"f2", ScalarType::kFloat16},
      {"i8", ScalarType::kInt64},   {"i4", ScalarType::kInt32},   {"i2", ScalarType::kInt16},
      {"i1", ScalarType::kInt8},    {"u1", ScalarType::kUInt8},   {"b1", ScalarType::kBool}};
  return types;
}

std::string numpyTypeCode(ScalarType dtype) {
  for (const auto& entry : numpyTypes())
    if (entry.second == dtype) return entry.first;
  throw InvalidInputError(std::string("cannot save numpy arrays of type ") + toString(dtype));
}

bool isWhitelistedGlobal(const std::string& name, Profile profile) {
  if (profile == Profile::kDataset)
    return name == kTrainingTuple || name == kNumpyDtype || isNumpyFrombuffer(name) || isNumpyScalar(name);
  return name == kOrderedDict || name == kRebuildTensor || name == kRebuildParameter || storageTypes().count(name);
}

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

// ---------------------------------------------------------------------------------------------------------------
// Writing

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

// ---------------------------------------------------------------------------------------------------------------
// PickleValue / PickleDict

PickleValue PickleValue::list(std::vector<PickleValue> items) {
  PickleValue v;
  v.kind_ = Kind::List;
  v.v_ = std::make_shared<std::vector<PickleValue>>(std::move(items));
  return v;
}

PickleValue PickleValue::tuple(std::vector<PickleValue> items) {
  PickleValue v = list(std::move(items));
  v.kind_ = Kind::Tuple;
  return v;
}

PickleValue PickleValue::dict(bool ordered) {
  PickleValue v;
  v.kind_ = Kind::Dict;
  auto d = std::make_shared<PickleDict>();
  d->ordered = ordered;
  v.v_ = std::move(d);
  return v;
}

PickleValue PickleValue::bytes(std::string data) {
  PickleValue v(std::move(data));
  v.kind_ = Kind::Bytes;
  return v;
}

PickleValue PickleValue::object(std::string qualified_name) {
  PickleValue v = dict();
  v.kind_ = Kind::Object;
  v.toObject().class_name = std::move(qualified_name);
  return v;
}

PickleValue PickleValue::global(std::string qualified_name) {
  PickleValue v(std::move(qualified_name));
  v.kind_ = Kind::Global;
  return v;
}

PickleValue PickleValue::storage(std::shared_ptr<ArrayStorage> storage) {
  PickleValue v;
  v.kind_ = Kind::Storage;
  v.v_ = std::move(storage);
  return v;
}

const char* PickleValue::kindName(Kind kind) {
  switch (kind) {
    case Kind::None: return "None";
    case Kind::Bool: return "bool";
    case Kind::Int: return "int";
    case Kind::Double: return "float";
    case Kind::String: return "str";
    case Kind::Bytes: return "bytes";
    case Kind::Object: return "object";
    case Kind::Array: return "tensor";
    case Kind::List: return "list";
    case Kind::Tuple: return "tuple";
    case Kind::Dict: return "dict";
    case Kind::Global: return "global";
    case Kind::Storage: return "storage";
  }
  return "?";
}

namespace {
[[noreturn]] void wrongKind(const char* expected, PickleValue::Kind actual) {
  throw FormatError(std::string("expected a ") + expected + ", found a " + PickleValue::kindName(actual));
}
}  // namespace

bool PickleValue::toBool() const {
  if (kind_ != Kind::Bool) wrongKind("bool", kind_);
  return std::get<bool>(v_);
}

int64_t PickleValue::toInt() const {
  if (kind_ != Kind::Int) wrongKind("int", kind_);
  return std::get<int64_t>(v_);
}

double PickleValue::toDouble() const {
  if (kind_ == Kind::Int) return static_cast<double>(std::get<int64_t>(v_));
  if (kind_ != Kind::Double) wrongKind("float", kind_);
  return std::get<double>(v_);
}

const std::string& PickleValue::toString() const {
  if (kind_ != Kind::String) wrongKind("str", kind_);
  return std::get<std::string>(v_);
}

const std::string& PickleValue::toBytes() const {
  if (kind_ != Kind::Bytes) wrongKind("bytes", kind_);
  return std::get<std::string>(v_);
}

PickleDict& PickleValue::toObject() const {
  if (kind_ != Kind::Object) wrongKind("object", kind_);
  return *std::get<std::shared_ptr<PickleDict>>(v_);
}

const NdArray& PickleValue::toArray() const {
  if (kind_ != Kind::Array) wrongKind("tensor", kind_);
  return *std::get<std::shared_ptr<NdArray>>(v_);
}

std::vector<PickleValue>& PickleValue::toList() const {
  if (kind_ != Kind::List && kind_ != Kind::Tuple) wrongKind("list", kind_);
  return *std::get<std::shared_ptr<std::vector<PickleValue>>>(v_);
}

PickleDict& PickleValue::toDict() const {
  if (kind_ != Kind::Dict) wrongKind("dict", kind_);
  return *std::get<std::shared_ptr<PickleDict>>(v_);
}

const std::string& PickleValue::toGlobal() const {
  if (kind_ != Kind::Global) wrongKind("global", kind_);
  return std::get<std::string>(v_);
}

const std::shared_ptr<ArrayStorage>& PickleValue::toStorage() const {
  if (kind_ != Kind::Storage) wrongKind("storage", kind_);
  return std::get<std::shared_ptr<ArrayStorage>>(v_);
}

const void* PickleValue::containerId() const {
  if (kind_ == Kind::List || kind_ == Kind::Tuple) return std::get<std::shared_ptr<std::vector<PickleValue>>>(v_).get();
  if (kind_ == Kind::Dict || kind_ == Kind::Object) return std::get<std::shared_ptr<PickleDict>>(v_).get();
  return nullptr;
}

void PickleDict::set(PickleValue key, PickleValue value) {
  size_t* slot = nullptr;
  if (key.isString()) {
    const auto r = string_index_.emplace(key.toString(), items_.size());
    slot = r.second ? nullptr : &r.first->second;
  } else if (key.isInt()) {
    const auto r = int_index_.emplace(key.toInt(), items_.size());
    slot = r.second ? nullptr : &r.first->second;
  } else {
    throw FormatError(std::string("dict key of type ") + PickleValue::kindName(key.kind()) + " is unsupported");
  }
  if (slot)
    items_[*slot].second = std::move(value);
  else
    items_.emplace_back(std::move(key), std::move(value));
}

const PickleValue* PickleDict::find(const std::string& key) const {
  const auto it = string_index_.find(key);
  return it == string_index_.end() ? nullptr : &items_[it->second].second;
}

const PickleValue* PickleDict::find(int64_t key) const {
  const auto it = int_index_.find(key);
  return it == int_index_.end() ? nullptr : &items_[it->second].second;
}

void PickleDict::clear() {
  // Move out first: destroying an item may re-enter this dict through a cycle.
  std::vector<Item> items = std::move(items_);
  auto attributes_moved = std::move(attributes);
  items_.clear();
  attributes.clear();
  string_index_.clear();
  int_index_.clear();
}

// ---------------------------------------------------------------------------------------------------------------
// Arrays and entry points

std::size_t elementSize(ScalarType type) {
  switch (type) {
    case ScalarType::kFloat64: case ScalarType::kInt64: return 8;
    case ScalarType::kFloat32: case ScalarType::kInt32: return 4;
    case ScalarType::kFloat16: case ScalarType::kBFloat16: case ScalarType::kInt16: return 2;
    case ScalarType::kInt8: case ScalarType::kUInt8: case ScalarType::kBool: return 1;
  }
  return 1;
}

const char* toString(ScalarType type) {
  switch (type) {
    case ScalarType::kFloat32: return "float32";
    case ScalarType::kFloat64: return "float64";
    case ScalarType::kFloat16: return "float16";
    case ScalarType::kBFloat16: return "bfloat16";
    case ScalarType::kInt64: return "int64";
    case ScalarType::kInt32: return "int32";
    case ScalarType::kInt16: return "int16";
    case ScalarType::kInt8: return "int8";
    case ScalarType::kUInt8: return "uint8";
    case ScalarType::kBool: return "bool";
  }
  return "?";
}

std::int64_t NdArray::numel() const {
  std::int64_t n = 1;
  for (std::int64_t s : shape) n *= s;
  return n;
}

NdArray NdArray::fromBytes(ScalarType dtype, std::vector<std::int64_t> shape, const void* bytes, std::size_t size) {
  if (size % elementSize(dtype)) throw InvalidInputError("array bytes are not a whole number of elements");
  auto buffer = std::shared_ptr<char>(new char[size ? size : 1], std::default_delete<char[]>());
  if (size) std::memcpy(buffer.get(), bytes, size);
  NdArray a;
  a.storage = std::make_shared<ArrayStorage>(ArrayStorage{buffer.get(), size, dtype, buffer});
  a.shape = std::move(shape);
  a.strides.assign(a.shape.size(), 1);
  for (std::size_t d = a.shape.size(); d-- > 1;) a.strides[d - 1] = a.strides[d] * a.shape[d];
  if (a.numel() != a.storage->numel()) throw InvalidInputError("array shape does not match its bytes");
  return a;
}

PickleValue unpickle(const char* data, std::size_t size, const std::string& where, const StorageLoader& storages) {
  Unpickler unpickler(data, size, storages, where, Profile::kTorch);
  return unpickler.load();
}

PickleValue unpickleDataset(const char* data, std::size_t size, const std::string& where) {
  const StorageLoader no_storages;  // dataset pickles hold their data in band
  Unpickler unpickler(data, size, no_storages, where, Profile::kDataset);
  return unpickler.load();
}

std::string pickleDataset(const PickleValue& value) { return Pickler(Profile::kDataset).pickle(value); }

std::string pickle(const PickleValue& value, std::vector<std::shared_ptr<ArrayStorage>>* storages) {
  Pickler pickler(Profile::kTorch);
  std::string out = pickler.pickle(value);
  if (storages) *storages = pickler.storages();
  return out;
}

}  // namespace io
}  // namespace pcl_hfl
