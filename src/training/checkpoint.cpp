// SPDX-License-Identifier: BSD-3-Clause
#include "training/checkpoint.h"

#include <map>
#include <mutex>

#include <pcl_hfl/exceptions.h>

#include "io/torch_archive.h"

namespace pcl_hfl {
namespace model {

using io::PickleValue;
using io::ScalarType;

namespace {

at::ScalarType atType(ScalarType t) {
  switch (t) {
    case ScalarType::kFloat32: return at::kFloat;
    case ScalarType::kFloat64: return at::kDouble;
    case ScalarType::kFloat16: return at::kHalf;
    case ScalarType::kBFloat16: return at::kBFloat16;
    case ScalarType::kInt64: return at::kLong;
    case ScalarType::kInt32: return at::kInt;
    case ScalarType::kInt16: return at::kShort;
    case ScalarType::kInt8: return at::kChar;
    case ScalarType::kUInt8: return at::kByte;
    case ScalarType::kBool: return at::kBool;
  }
  throw InvalidInputError("unknown array type");
}

ScalarType arrayType(at::ScalarType t) {
  for (ScalarType s : {ScalarType::kFloat32, ScalarType::kFloat64, ScalarType::kFloat16, ScalarType::kBFloat16,
                       ScalarType::kInt64, ScalarType::kInt32, ScalarType::kInt16, ScalarType::kInt8,
                       ScalarType::kUInt8, ScalarType::kBool})
    if (atType(s) == t) return s;
  throw InvalidInputError(std::string("cannot save tensors of dtype ") + c10::toString(t));
}

// Arrays made from tensors of one storage must share one ArrayStorage, or the storage would be written twice. An
// entry lives as long as the arrays do (the ArrayStorage holds the tensor, hence its storage, so a key is never
// reused while its entry is alive).
std::shared_ptr<io::ArrayStorage> sharedStorage(const at::Tensor& t) {
  static std::mutex mutex;
  static std::map<const void*, std::weak_ptr<io::ArrayStorage>> live;
  std::lock_guard<std::mutex> lock(mutex);
  for (auto it = live.begin(); it != live.end();) it = it->second.expired() ? live.erase(it) : std::next(it);
  const void* key = t.storage().unsafeGetStorageImpl();
  if (auto existing = live[key].lock()) return existing;
  auto owner = std::make_shared<at::Tensor>(t);
  auto storage = std::make_shared<io::ArrayStorage>(io::ArrayStorage{
      static_cast<char*>(t.storage().data()), t.storage().nbytes(), arrayType(t.scalar_type()), owner});
  live[key] = storage;
  return storage;
}

}  // namespace

at::Tensor toTensor(const PickleValue& v) {
  const io::NdArray& a = v.toArray();  // FormatError unless an array
  const auto options = at::TensorOptions().dtype(atType(a.dtype()));
  const std::shared_ptr<io::ArrayStorage> storage = a.storage;
  const at::Tensor flat = storage->nbytes == 0
                              ? at::empty({0}, options)
                              : at::from_blob(storage->data, {storage->numel()}, [storage](void*) {}, options);
  return flat.as_strided(a.shape, a.strides, a.offset);
}

PickleValue toPickle(const at::Tensor& tensor) {
  if (!tensor.defined()) throw InvalidInputError("cannot save an undefined tensor");
  if (tensor.layout() != at::kStrided || tensor.is_quantized())
    throw InvalidInputError("cannot save a non-strided tensor");
  const at::Tensor t = tensor.device().is_cpu() ? tensor : tensor.cpu();
  io::NdArray a;
  a.storage = sharedStorage(t);
  a.shape.assign(t.sizes().begin(), t.sizes().end());
  a.strides.assign(t.strides().begin(), t.strides().end());
  a.offset = t.storage_offset();
  return PickleValue(std::move(a));
}

StateDict toTensors(const ArrayStateDict& arrays) {
  StateDict sd;
  sd.reserve(arrays.size());
  for (const auto& nt : arrays) sd.push_back({nt.name, toTensor(PickleValue(nt.array))});
  return sd;
}

StateDict loadStateDict(const std::string& path, CheckpointEntry entry) { return toTensors(readStateDict(path, entry)); }

StateDict loadAveragedStateDict(const std::vector<std::string>& paths, CheckpointEntry entry) {
  return toTensors(readAveragedStateDict(paths, entry));
}

ArrayStateDict toArrays(const StateDict& sd) {
  ArrayStateDict arrays;
  arrays.reserve(sd.size());
  for (const auto& nt : sd) arrays.push_back({nt.name, toPickle(nt.tensor).toArray()});
  return arrays;
}

PickleValue stateDictToPickle(const StateDict& sd) { return stateDictToPickle(toArrays(sd)); }

void saveStateDict(const std::string& path, const StateDict& sd) { writeStateDict(path, toArrays(sd)); }

void saveTrainingCheckpoint(const std::string& path, int64_t epoch, const StateDict& model,
                            const std::vector<std::pair<std::string, PickleValue>>& extra) {
  PickleValue top = PickleValue::dict();
  top.toDict().set("epoch", epoch);
  top.toDict().set("model_state_dict", stateDictToPickle(model));
  for (const auto& entry : extra) {
    if (top.toDict().find(entry.first)) throw InvalidInputError("checkpoint entry '" + entry.first + "' repeated");
    top.toDict().set(entry.first, entry.second);
  }
  io::saveTorchArchive(path, top);
}

}  // namespace model
}  // namespace pcl_hfl
