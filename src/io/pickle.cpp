#include "io/pickle.h"

#include <algorithm>
#include <cstring>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <unordered_set>

#include <zlib.h>

#include <c10/util/Exception.h>
#include <caffe2/serialize/inline_container.h>

#include "io/mapped_file.h"

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>

namespace pcl_hfl {
namespace io {

namespace {

// Deeper nesting than any checkpoint needs; bounds recursion when writing and when destroying loaded values.
constexpr int kMaxDepth = 100;

const std::string kOrderedDict = "collections.OrderedDict";
const std::string kRebuildTensor = "torch._utils._rebuild_tensor_v2";
const std::string kRebuildParameter = "torch._utils._rebuild_parameter";

// The typed storage classes torch.save names in persistent ids.
const std::map<std::string, at::ScalarType>& storageTypes() {
  static const std::map<std::string, at::ScalarType> types = {
      {"torch.FloatStorage", at::kFloat},   {"torch.DoubleStorage", at::kDouble}, {"torch.HalfStorage", at::kHalf},
      {"torch.BFloat16Storage", at::kBFloat16}, {"torch.LongStorage", at::kLong}, {"torch.IntStorage", at::kInt},
      {"torch.ShortStorage", at::kShort},   {"torch.CharStorage", at::kChar},     {"torch.ByteStorage", at::kByte},
      {"torch.BoolStorage", at::kBool}};
  return types;
}

std::string storageTypeName(at::ScalarType dtype) {
  for (const auto& entry : storageTypes())
    if (entry.second == dtype) return entry.first;
  throw InvalidInputError(std::string("cannot save tensors of dtype ") + c10::toString(dtype));
}

bool isWhitelistedGlobal(const std::string& name) {
  return name == kOrderedDict || name == kRebuildTensor || name == kRebuildParameter || storageTypes().count(name);
}

std::string firstLine(const char* what) {
  const std::string s(what);
  return s.substr(0, s.find('\n'));
}

// ---------------------------------------------------------------------------------------------------------------
// Reading

// PyTorch builds miniz without CRC checks, so a flipped byte in a tensor would load silently. The central directory
// gives each record's CRC-32; loadPickleFile compares it with zlib's for every record it reads. It also says whether
// a record is stored uncompressed (as torch.save writes them), so it can be used in place from a file mapping.
class RecordCrcs {
 public:
  struct Entry {
    uint32_t crc = 0;
    bool stored = false;  ///< compression method 0
    uint64_t size = 0;    ///< uncompressed size (32-bit field; zip64 sizes are not used in place)
  };

  explicit RecordCrcs(const std::string& path) : path_(path) {
    std::ifstream in(path, std::ios::binary | std::ios::ate);
    const uint64_t size = static_cast<uint64_t>(in.tellg());
    const uint64_t tail_size = std::min<uint64_t>(size, 65557);  // EOCD (22) + longest comment
    const std::string tail = readAt(in, size - tail_size, tail_size);
    const size_t eocd = tail.rfind(std::string("PK\x05\x06", 4));
    if (eocd == std::string::npos || tail.size() - eocd < 22) bad("no end of central directory");
    uint64_t entries = le(tail, eocd + 10, 2);
    uint64_t cd_size = le(tail, eocd + 12, 4);
    uint64_t cd_offset = le(tail, eocd + 16, 4);
    if (entries == 0xffff || cd_size == 0xffffffff || cd_offset == 0xffffffff) {
      // zip64: the locator just before the EOCD points at the zip64 EOCD record.
      if (eocd < 20 || tail.compare(eocd - 20, 4, "PK\x06\x07") != 0) bad("no zip64 locator");
      const std::string z64 = readAt(in, le(tail, eocd - 20 + 8, 8), 56);
      if (z64.compare(0, 4, "PK\x06\x06") != 0) bad("no zip64 end of central directory");
      entries = le(z64, 32, 8);
      cd_size = le(z64, 40, 8);
      cd_offset = le(z64, 48, 8);
    }
    if (cd_offset > size || cd_size > size - cd_offset) bad("central directory outside the file");
    const std::string cd = readAt(in, cd_offset, cd_size);
    size_t pos = 0;
    for (uint64_t i = 0; i < entries; ++i) {
      if (cd.size() - pos < 46 || cd.compare(pos, 4, "PK\x01\x02") != 0) bad("corrupt central directory");
      Entry entry;
      entry.stored = le(cd, pos + 10, 2) == 0;
      entry.crc = static_cast<uint32_t>(le(cd, pos + 16, 4));
      entry.size = le(cd, pos + 24, 4);
      if (entry.size == 0xffffffff) entry.stored = false;
      const size_t name_len = le(cd, pos + 28, 2), extra_len = le(cd, pos + 30, 2), comment_len = le(cd, pos + 32, 2);
      if (cd.size() - pos - 46 < name_len + extra_len + comment_len) bad("corrupt central directory");
      const std::string name = cd.substr(pos + 46, name_len);
      if (i == 0) prefix_ = name.substr(0, name.find('/') + 1);  // as PyTorchStreamReader: the first entry's folder
      crcs_[name] = entry;
      pos += 46 + name_len + extra_len + comment_len;
    }
  }

  const Entry& entry(const std::string& record) const {
    const auto it = crcs_.find(prefix_ + record);
    if (it == crcs_.end()) bad("record '" + record + "' missing from the central directory");
    return it->second;
  }

  void check(const std::string& record, const char* bytes, size_t size) const {
    uLong running = ::crc32(0L, Z_NULL, 0);
    // zlib's length argument is 32-bit: feed large records in chunks.
    for (size_t off = 0; off < size; off += (1u << 30)) {
      const size_t n = std::min<size_t>(size - off, 1u << 30);
      running = ::crc32(running, reinterpret_cast<const Bytef*>(bytes + off), static_cast<uInt>(n));
    }
    if (static_cast<uint32_t>(running) != entry(record).crc) bad("record '" + record + "' fails its CRC check");
  }

 private:
  [[noreturn]] void bad(const std::string& why) const { throw FormatError("'" + path_ + "' is corrupt: " + why); }
  std::string readAt(std::ifstream& in, uint64_t offset, uint64_t n) const {
    std::string buf(n, '\0');
    in.seekg(static_cast<std::streamoff>(offset));
    if (!in.read(&buf[0], static_cast<std::streamsize>(n))) bad("short read");
    return buf;
  }
  uint64_t le(const std::string& b, size_t at, size_t n) const {
    if (at > b.size() || b.size() - at < n) bad("truncated zip structure");
    uint64_t v = 0;
    for (size_t i = 0; i < n; ++i) v |= static_cast<uint64_t>(static_cast<uint8_t>(b[at + i])) << (8 * i);
    return v;
  }

  std::string path_;
  std::string prefix_;
  std::unordered_map<std::string, Entry> crcs_;
};

using StorageLoader = std::function<at::Tensor(const std::string& key, at::ScalarType dtype, int64_t numel)>;

class Unpickler {
 public:
  Unpickler(const std::string& data, StorageLoader loader, std::string where)
      : data_(data), loader_(std::move(loader)), where_(std::move(where)) {}

  ~Unpickler() {
    // Emptying every container breaks cycles and deep chains a hostile file may have built; what the result
    // references was validated (acyclic, shallow) and is kept by releaseResult().
    for (PickleValue& c : created_) {
      if (kept_.count(c.containerId())) continue;
      if (c.kind() == PickleValue::Kind::Dict)
        c.toDict().clear();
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
    if (n > data_.size() - pos_) fail("truncated");
    const char* p = data_.data() + pos_;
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
    const size_t end = data_.find('\n', pos_);
    if (end == std::string::npos) fail("truncated");
    std::string line = data_.substr(pos_, end - pos_);
    pos_ = end + 1;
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
    const auto k = v.kind();
    if (k == PickleValue::Kind::List || k == PickleValue::Kind::Tuple || k == PickleValue::Kind::Dict)
      created_.push_back(v);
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
    if (n > data_.size()) fail("truncated");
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
    if (!isWhitelistedGlobal(name)) fail("uses forbidden global '" + name + "'");
    push(PickleValue::global(name));
  }

  // ('storage', torch.XStorage, key, location, numel): every key is read once, later ids share the tensor.
  void persistentLoad() {
    const PickleValue pid = pop();
    if (pid.kind() != PickleValue::Kind::Tuple) fail("persistent id is not a tuple");
    const auto& f = pid.toList();
    if (f.size() != 5 || !f[0].isString() || f[0].toString() != "storage" ||
        f[1].kind() != PickleValue::Kind::Global || !f[2].isString() || !f[4].isInt())
      fail("persistent id is not a tensor storage");
    const auto type = storageTypes().find(f[1].toGlobal());
    if (type == storageTypes().end()) fail("persistent id names '" + f[1].toGlobal() + "', not a storage type");
    const std::string& key = f[2].toString();
    const int64_t numel = f[4].toInt();
    if (numel < 0) fail("storage '" + key + "' has a negative size");
    auto it = storages_.find(key);
    if (it == storages_.end()) {
      it = storages_.emplace(key, loader_(key, type->second, numel)).first;
    } else if (it->second.scalar_type() != type->second || it->second.numel() != numel) {
      fail("storage '" + key + "' is used with two different types or sizes");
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
    if (name == kOrderedDict) {
      if (!a.empty()) fail("OrderedDict with constructor arguments");
      push(PickleValue::dict(true));
    } else if (name == kRebuildTensor) {
      push(rebuildTensor(a));
    } else if (name == kRebuildParameter) {
      // (data, requires_grad, backward_hooks): a Parameter is its data here.
      if (a.size() != 3 || !a[0].isTensor()) fail("_rebuild_parameter with unexpected arguments");
      push(a[0]);
    } else {
      fail("cannot call '" + name + "'");
    }
  }

  // (storage, storage_offset, size, stride, requires_grad, backward_hooks[, metadata])
  PickleValue rebuildTensor(const std::vector<PickleValue>& a) {
    if ((a.size() != 6 && a.size() != 7) || a[0].kind() != PickleValue::Kind::Storage || !a[1].isInt() ||
        a[2].kind() != PickleValue::Kind::Tuple || a[3].kind() != PickleValue::Kind::Tuple)
      fail("_rebuild_tensor_v2 with unexpected arguments");
    const at::Tensor& storage = a[0].toStorage();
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
    if (overflow || (empty ? offset > storage.numel() : last >= storage.numel()))
      fail("tensor view exceeds its storage of " + std::to_string(storage.numel()) + " elements");
    return storage.as_strided(sizes, strides, offset);
  }

  int64_t intOf(const PickleValue& v) {
    if (!v.isInt()) fail("tensor size/stride is not an integer");
    return v.toInt();
  }

  void build() {
    const PickleValue state = pop();
    PickleValue& inst = top();
    if (!inst.isDict() || !state.isDict()) fail("BUILD on a " + std::string(PickleValue::kindName(inst.kind())));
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
      if (k == PickleValue::Kind::Global) fail("result holds the bare global '" + v.toGlobal() + "'");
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

  const std::string& data_;
  StorageLoader loader_;
  std::string where_;
  size_t pos_ = 0;
  std::vector<PickleValue> stack_;
  std::vector<size_t> marks_;
  std::unordered_map<uint64_t, PickleValue> memo_;
  std::map<std::string, at::Tensor> storages_;
  std::vector<PickleValue> created_;
  std::unordered_set<const void*> kept_;
};

// ---------------------------------------------------------------------------------------------------------------
// Writing

class Pickler {
 public:
  std::string pickle(const PickleValue& v) {
    out_ = "\x80\x02";  // PROTO 2, what torch.save uses
    write(v, 0);
    out_ += '.';
    return out_;
  }
  const std::vector<at::Tensor>& storages() const { return storages_; }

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
      case PickleValue::Kind::Tensor: return writeTensor(v.toTensor());
      case PickleValue::Kind::Tuple: return writeTuple(v.toList(), depth);
      case PickleValue::Kind::List:
        op(']');
        if (v.toList().empty()) return;
        op('(');
        for (const auto& item : v.toList()) write(item, depth + 1);
        return op('e');
      case PickleValue::Kind::Dict: {
        const PickleDict& d = v.toDict();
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
  void writeTensor(const at::Tensor& tensor) {
    if (!tensor.defined()) throw InvalidInputError("cannot pickle an undefined tensor");
    if (tensor.layout() != at::kStrided || tensor.is_quantized())
      throw InvalidInputError("cannot pickle a non-strided tensor");
    const at::Tensor t = tensor.device().is_cpu() ? tensor : tensor.cpu();
    const std::string type = storageTypeName(t.scalar_type());
    const void* impl = t.storage().unsafeGetStorageImpl();
    auto it = storage_keys_.find(impl);
    if (it == storage_keys_.end()) {
      it = storage_keys_.emplace(impl, storages_.size()).first;
      storages_.push_back(t);
    } else if (storages_[it->second].scalar_type() != t.scalar_type()) {
      throw InvalidInputError("cannot pickle two tensors of different dtypes sharing one storage");
    }
    const int64_t numel = static_cast<int64_t>(t.storage().nbytes() / t.element_size());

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
    writeInt(t.storage_offset());
    std::vector<PickleValue> sizes, strides;
    for (int64_t s : t.sizes()) sizes.emplace_back(s);
    for (int64_t s : t.strides()) strides.emplace_back(s);
    writeTuple(sizes, 0);
    writeTuple(strides, 0);
    op('\x89');
    writeEmptyOrderedDict();
    op('t');
    op('R');
  }

  std::string out_;
  std::vector<at::Tensor> storages_;  // one representative tensor per storage, in key order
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

PickleValue PickleValue::global(std::string qualified_name) {
  PickleValue v(std::move(qualified_name));
  v.kind_ = Kind::Global;
  return v;
}

PickleValue PickleValue::storage(at::Tensor flat) {
  PickleValue v(std::move(flat));
  v.kind_ = Kind::Storage;
  return v;
}

const char* PickleValue::kindName(Kind kind) {
  switch (kind) {
    case Kind::None: return "None";
    case Kind::Bool: return "bool";
    case Kind::Int: return "int";
    case Kind::Double: return "float";
    case Kind::String: return "str";
    case Kind::Tensor: return "tensor";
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

const at::Tensor& PickleValue::toTensor() const {
  if (kind_ != Kind::Tensor) wrongKind("tensor", kind_);
  return std::get<at::Tensor>(v_);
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

const at::Tensor& PickleValue::toStorage() const {
  if (kind_ != Kind::Storage) wrongKind("storage", kind_);
  return std::get<at::Tensor>(v_);
}

const void* PickleValue::containerId() const {
  if (kind_ == Kind::List || kind_ == Kind::Tuple) return std::get<std::shared_ptr<std::vector<PickleValue>>>(v_).get();
  if (kind_ == Kind::Dict) return std::get<std::shared_ptr<PickleDict>>(v_).get();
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
// Files

PickleValue loadPickleFile(const std::string& path) {
  {
    std::ifstream probe(path, std::ios::binary);
    if (!probe) throw IOError("cannot open '" + path + "': " + std::strerror(errno));
  }
  std::unique_ptr<caffe2::serialize::PyTorchStreamReader> reader;
  try {
    reader = std::make_unique<caffe2::serialize::PyTorchStreamReader>(path);
  } catch (const c10::Error& e) {
    throw FormatError("'" + path + "' is not a torch zip archive (" + firstLine(e.what_without_backtrace()) + ")");
  }
  const RecordCrcs crcs(path);
  auto record = [&](const std::string& name) {
    if (!reader->hasRecord(name)) throw FormatError("'" + path + "' has no record '" + name + "'");
    try {
      at::DataPtr ptr;
      size_t size = 0;
      std::tie(ptr, size) = reader->getRecord(name);
      std::string bytes(static_cast<const char*>(ptr.get()), size);
      crcs.check(name, bytes.data(), bytes.size());
      return bytes;
    } catch (const c10::Error& e) {
      throw FormatError("'" + path + "': record '" + name + "' is corrupt (" +
                        firstLine(e.what_without_backtrace()) + ")");
    }
  };
  if (reader->hasRecord("byteorder") && record("byteorder") != "little")
    throw FormatError("'" + path + "' holds big-endian tensors, which are unsupported");
  const std::string pickle = record("data.pkl");
  // Tensors are used in place from a private (copy-on-write) mapping of the file instead of being copied to the
  // heap: loading weights then never holds them twice, and each record's pages go back when its last tensor dies.
  const auto mapping = std::make_shared<const MappedFile>(path, MappedFile::Access::kCopyOnWrite);
  Unpickler unpickler(pickle, [&](const std::string& key, at::ScalarType dtype, int64_t numel) {
    const std::string name = "data/" + key;
    if (!reader->hasRecord(name)) throw FormatError("'" + path + "' has no record '" + name + "'");
    const RecordCrcs::Entry& entry = crcs.entry(name);
    // Compare before allocating, so a corrupt size cannot request absurd memory.
    const uint64_t expected = static_cast<uint64_t>(numel) * c10::elementSize(dtype);
    if (expected / c10::elementSize(dtype) != static_cast<uint64_t>(numel) || (entry.stored && entry.size != expected))
      throw FormatError("'" + path + "': storage '" + key + "' has " + std::to_string(entry.size) +
                        " bytes, expected " + std::to_string(numel) + " elements");
    const auto options = at::TensorOptions().dtype(dtype);
    const size_t offset = entry.stored ? reader->getRecordOffset(name) : 0;
    if (entry.stored && expected > 0 && offset % c10::elementSize(dtype) == 0 && offset <= mapping->size() &&
        expected <= mapping->size() - offset) {
      char* data = mapping->writableData() + offset;
      crcs.check(name, data, expected);
      mapping->release(offset, expected);  // paged back in from the page cache when used
      return at::from_blob(data, {numel}, [mapping, offset, expected](void*) { mapping->release(offset, expected); },
                           options);
    }
    // Compressed (re-zipped) or unaligned records: decompress through the reader into the heap.
    const std::string bytes = record(name);
    if (bytes.size() != expected)
      throw FormatError("'" + path + "': storage '" + key + "' has " + std::to_string(bytes.size()) +
                        " bytes, expected " + std::to_string(numel) + " elements");
    const at::Tensor flat = at::empty({numel}, options);
    if (!bytes.empty()) std::memcpy(flat.data_ptr(), bytes.data(), bytes.size());
    return flat;
  }, path);
  return unpickler.load();
}

void savePickleFile(const std::string& path, const PickleValue& value) {
  Pickler pickler;
  const std::string pickle = pickler.pickle(value);
  AtomicFileWriter file(path);
  try {
    std::ostream& out = file.stream();
    caffe2::serialize::PyTorchStreamWriter writer([&out](const void* data, size_t n) -> size_t {
      out.write(static_cast<const char*>(data), static_cast<std::streamsize>(n));
      return out ? n : 0;
    });
    writer.writeRecord("data.pkl", pickle.data(), pickle.size());
    writer.writeRecord("byteorder", "little", 6);  // torch >= 2.1 reads it; older versions ignore it
    const auto& storages = pickler.storages();
    for (size_t k = 0; k < storages.size(); ++k) {
      const c10::Storage& s = storages[k].storage();
      writer.writeRecord("data/" + std::to_string(k), s.data(), s.nbytes());
    }
    writer.writeEndOfFile();
  } catch (const c10::Error& e) {
    throw IOError("cannot write '" + path + "' (" + firstLine(e.what_without_backtrace()) + ")");
  }
  file.commit();
}

}  // namespace io
}  // namespace pcl_hfl
