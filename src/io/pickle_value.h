// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file pickle_value.h The values pickles hold, as the reader returns them and the writer takes them: Python
 *  values (PickleValue, PickleDict) and tensors or numpy arrays (NdArray over a shared ArrayStorage). */
#include <cstdint>
#include <memory>
#include <string>
#include <unordered_map>
#include <utility>
#include <variant>
#include <vector>

namespace pcl_hfl {
namespace io {

/** Element types of tensors and arrays, named as torch's storage classes name them. */
enum class ScalarType : std::uint8_t { kFloat32, kFloat64, kFloat16, kBFloat16, kInt64, kInt32, kInt16, kInt8, kUInt8, kBool };
std::size_t elementSize(ScalarType type);
const char* toString(ScalarType type);

/** The bytes behind one or more arrays, kept alive by `owner` (a file mapping, a heap buffer, a tensor). */
struct ArrayStorage {
  char* data = nullptr;
  std::size_t nbytes = 0;
  ScalarType dtype = ScalarType::kFloat32;
  std::shared_ptr<void> owner;

  std::int64_t numel() const { return static_cast<std::int64_t>(nbytes / elementSize(dtype)); }
};

/** A strided view of a storage (element offsets and strides), as torch's `_rebuild_tensor_v2` describes one. */
struct NdArray {
  std::shared_ptr<ArrayStorage> storage;
  std::vector<std::int64_t> shape;
  std::vector<std::int64_t> strides;
  std::int64_t offset = 0;

  ScalarType dtype() const { return storage->dtype; }
  std::int64_t numel() const;
  /** A contiguous array holding a copy of \p bytes (which must be a whole number of elements). */
  static NdArray fromBytes(ScalarType dtype, std::vector<std::int64_t> shape, const void* bytes, std::size_t size);
};

class PickleDict;

/** One Python value. Lists, tuples and dicts are held by shared pointer, so copies share the container (as Python
 *  references do); use the accessors to read, and the factory functions to build values for writing. */
class PickleValue {
 public:
  /** Global and Storage only exist while unpickling (a whitelisted class reference, a tensor storage); loaded
   *  results never contain them and the writer rejects them. Bytes (Python bytes or bytearray) and Object (an
   *  instance of a whitelisted class, e.g. a TrainingTuple) belong to the dataset profile. */
  enum class Kind { None, Bool, Int, Double, String, Bytes, Array, List, Tuple, Dict, Object, Global, Storage };

  PickleValue() = default;
  PickleValue(bool b) : kind_(Kind::Bool), v_(b) {}
  PickleValue(int i) : PickleValue(static_cast<int64_t>(i)) {}
  PickleValue(int64_t i) : kind_(Kind::Int), v_(i) {}
  PickleValue(double d) : kind_(Kind::Double), v_(d) {}
  PickleValue(std::string s) : kind_(Kind::String), v_(std::move(s)) {}
  PickleValue(const char* s) : PickleValue(std::string(s)) {}
  PickleValue(NdArray a) : kind_(Kind::Array), v_(std::make_shared<NdArray>(std::move(a))) {}

  static PickleValue list(std::vector<PickleValue> items = {});
  static PickleValue tuple(std::vector<PickleValue> items = {});
  /** A plain dict, or a collections.OrderedDict when `ordered` (both keep insertion order here). */
  static PickleValue dict(bool ordered = false);
  static PickleValue bytes(std::string data);
  /** An instance of the class `qualified_name` (module.Class) whose attributes are the items of toObject(). */
  static PickleValue object(std::string qualified_name);
  static PickleValue global(std::string qualified_name);
  static PickleValue storage(std::shared_ptr<ArrayStorage> storage);

  Kind kind() const { return kind_; }
  bool isNone() const { return kind_ == Kind::None; }
  bool isInt() const { return kind_ == Kind::Int; }
  bool isString() const { return kind_ == Kind::String; }
  bool isArray() const { return kind_ == Kind::Array; }
  bool isDict() const { return kind_ == Kind::Dict; }
  bool isObject() const { return kind_ == Kind::Object; }

  /** Typed access. \throws FormatError naming the expected and the actual kind. */
  bool toBool() const;
  int64_t toInt() const;
  double toDouble() const;  ///< also accepts an Int, as Python arithmetic would
  const std::string& toString() const;
  const std::string& toBytes() const;
  const NdArray& toArray() const;
  /** The items of a List or a Tuple. */
  std::vector<PickleValue>& toList() const;
  PickleDict& toDict() const;
  /** An Object's attributes (string keys, in the order BUILD set them); its class is PickleDict::class_name. */
  PickleDict& toObject() const;
  const std::string& toGlobal() const;
  const std::shared_ptr<ArrayStorage>& toStorage() const;

  static const char* kindName(Kind kind);
  /** Identity of the shared container (List/Tuple/Dict/Object), nullptr otherwise: lets walkers detect sharing and
   *  cycles. */
  const void* containerId() const;

 private:
  Kind kind_ = Kind::None;
  std::variant<std::monostate, bool, int64_t, double, std::string, std::shared_ptr<NdArray>,
               std::shared_ptr<std::vector<PickleValue>>, std::shared_ptr<PickleDict>, std::shared_ptr<ArrayStorage>>
      v_;
};

/** An insertion-ordered dict with String or Int keys (what state dicts and optimizer states use). Assigning an
 *  existing key replaces its value in place, as in Python. */
class PickleDict {
 public:
  using Item = std::pair<PickleValue, PickleValue>;

  /** \throws FormatError for a key that is neither String nor Int. */
  void set(PickleValue key, PickleValue value);
  /** nullptr when absent. */
  const PickleValue* find(const std::string& key) const;
  const PickleValue* find(int64_t key) const;
  const std::vector<Item>& items() const { return items_; }
  size_t size() const { return items_.size(); }
  /** Drops every item and attribute; breaks reference cycles. */
  void clear();

  /** collections.OrderedDict rather than dict: what torch's state_dict() returns. */
  bool ordered = false;
  /** Instance attributes restored by BUILD, e.g. the `_metadata` of a state dict. */
  std::vector<std::pair<std::string, PickleValue>> attributes;
  /** Only for an Object: its class, e.g. "datasets.base_datasets.TrainingTuple". */
  std::string class_name;

 private:
  std::vector<Item> items_;
  std::unordered_map<std::string, size_t> string_index_;
  std::unordered_map<int64_t, size_t> int_index_;
};

}  // namespace io
}  // namespace pcl_hfl
