#pragma once
/** \file pickle.h A safe subset of Python pickle for torch.save files (zip format), reading and writing.
 *
 *  Only the opcodes that state dicts and simple training checkpoints use are understood, and only whitelisted
 *  globals are resolved (collections.OrderedDict, torch._utils._rebuild_tensor_v2/_rebuild_parameter and the typed
 *  torch.*Storage classes). Nothing is ever executed: anything else is a FormatError naming the opcode or global. */
#include <cstdint>
#include <memory>
#include <string>
#include <unordered_map>
#include <utility>
#include <variant>
#include <vector>

#include <ATen/ATen.h>

namespace pcl_hfl {
namespace io {

class PickleDict;

/** One Python value. Lists, tuples and dicts are held by shared pointer, so copies share the container (as Python
 *  references do); use the accessors to read, and the factory functions to build values for writing. */
class PickleValue {
 public:
  /** Global and Storage only exist while unpickling (a whitelisted class reference, a tensor storage); loaded
   *  results never contain them and the writer rejects them. */
  enum class Kind { None, Bool, Int, Double, String, Tensor, List, Tuple, Dict, Global, Storage };

  PickleValue() = default;
  PickleValue(bool b) : kind_(Kind::Bool), v_(b) {}
  PickleValue(int i) : PickleValue(static_cast<int64_t>(i)) {}
  PickleValue(int64_t i) : kind_(Kind::Int), v_(i) {}
  PickleValue(double d) : kind_(Kind::Double), v_(d) {}
  PickleValue(std::string s) : kind_(Kind::String), v_(std::move(s)) {}
  PickleValue(const char* s) : PickleValue(std::string(s)) {}
  PickleValue(at::Tensor t) : kind_(Kind::Tensor), v_(std::move(t)) {}

  static PickleValue list(std::vector<PickleValue> items = {});
  static PickleValue tuple(std::vector<PickleValue> items = {});
  /** A plain dict, or a collections.OrderedDict when `ordered` (both keep insertion order here). */
  static PickleValue dict(bool ordered = false);
  static PickleValue global(std::string qualified_name);
  static PickleValue storage(at::Tensor flat);

  Kind kind() const { return kind_; }
  bool isNone() const { return kind_ == Kind::None; }
  bool isInt() const { return kind_ == Kind::Int; }
  bool isString() const { return kind_ == Kind::String; }
  bool isTensor() const { return kind_ == Kind::Tensor; }
  bool isDict() const { return kind_ == Kind::Dict; }

  /** Typed access. \throws FormatError naming the expected and the actual kind. */
  bool toBool() const;
  int64_t toInt() const;
  double toDouble() const;  ///< also accepts an Int, as Python arithmetic would
  const std::string& toString() const;
  const at::Tensor& toTensor() const;
  /** The items of a List or a Tuple. */
  std::vector<PickleValue>& toList() const;
  PickleDict& toDict() const;
  const std::string& toGlobal() const;
  const at::Tensor& toStorage() const;

  static const char* kindName(Kind kind);
  /** Identity of the shared container (List/Tuple/Dict), nullptr otherwise: lets walkers detect sharing/cycles. */
  const void* containerId() const;

 private:
  Kind kind_ = Kind::None;
  std::variant<std::monostate, bool, int64_t, double, std::string, at::Tensor,
               std::shared_ptr<std::vector<PickleValue>>, std::shared_ptr<PickleDict>>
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

 private:
  std::vector<Item> items_;
  std::unordered_map<std::string, size_t> string_index_;
  std::unordered_map<int64_t, size_t> int_index_;
};

/** Reads a torch.save zip archive (any top folder name) and unpickles its data.pkl, reading each tensor storage
 *  once (tensors that share a storage in the file share it in memory). Every record's CRC-32 is verified. Storages
 *  stored uncompressed (all that torch.save writes) are used in place from a copy-on-write mapping of the file:
 *  no heap copy, writes stay private, and pages return to the system as the tensors die. Copy tensors you keep
 *  for long (as loading into a model does): a file truncated in place while mapped would fault on access.
 *  \throws IOError if the file cannot be read, FormatError if it is not a torch zip archive, is truncated or corrupt,
 *  or uses an opcode/global outside the whitelist. */
PickleValue loadPickleFile(const std::string& path);

/** Writes `value` the way torch.save does (zip format, protocol 2, one record per storage), atomically.
 *  Tensors are written as CPU little-endian storages with their offset and strides.
 *  \throws InvalidInputError for values that cannot be written (Global/Storage kinds, nesting deeper than 100,
 *  cycles, tensors sharing a storage with different dtypes), IOError if the file cannot be written. */
void savePickleFile(const std::string& path, const PickleValue& value);

}  // namespace io
}  // namespace pcl_hfl
