// SPDX-License-Identifier: BSD-3-Clause
#include "io/pickle_value.h"

#include <cstring>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace io {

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
// Arrays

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

}  // namespace io
}  // namespace pcl_hfl
