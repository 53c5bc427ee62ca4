#include "model/checkpoint.h"

#include <map>
#include <mutex>
#include <unordered_map>
#include <unordered_set>

#include <pcl_hfl/exceptions.h>

#include "io/torch_archive.h"

namespace pcl_hfl {
namespace model {

using io::PickleValue;
using io::ScalarType;

namespace {

bool isStateDict(const PickleValue& v) {
  if (!v.isDict()) return false;
  for (const auto& item : v.toDict().items())
    if (!item.first.isString() || !item.second.isArray()) return false;
  return true;
}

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

const PickleValue& entryOf(const PickleValue& top, const std::string& key, const std::string& path) {
  const PickleValue* v = top.isDict() ? top.toDict().find(key) : nullptr;
  if (!v) throw FormatError("'" + path + "' has no '" + key + "' entry");
  return *v;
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

StateDict stateDictFromPickle(const PickleValue& v, const std::string& what) {
  if (!v.isDict()) throw FormatError(what + " is a " + PickleValue::kindName(v.kind()) + ", not a state dict");
  StateDict sd;
  sd.reserve(v.toDict().size());
  for (const auto& item : v.toDict().items()) {
    if (!item.first.isString()) throw FormatError(what + " has a non-string key");
    if (!item.second.isArray())
      throw FormatError(what + " maps '" + item.first.toString() + "' to a " +
                        PickleValue::kindName(item.second.kind()) + ", not a tensor");
    sd.push_back({item.first.toString(), toTensor(item.second)});
  }
  return sd;
}

StateDict loadStateDict(const std::string& path, CheckpointEntry entry) {
  const PickleValue top = io::loadTorchArchive(path);
  if (!top.isDict())
    throw FormatError("'" + path + "' holds a " + PickleValue::kindName(top.kind()) + ", not a checkpoint");
  switch (entry) {
    case CheckpointEntry::Auto:
      if (isStateDict(top)) return stateDictFromPickle(top, "'" + path + "'");
      if (!top.toDict().find("model_state_dict"))
        throw FormatError("'" + path + "' is neither a state dict nor a checkpoint with 'model_state_dict'");
      return stateDictFromPickle(entryOf(top, "model_state_dict", path), "'" + path + "' model_state_dict");
    case CheckpointEntry::Model:
      return stateDictFromPickle(entryOf(top, "model_state_dict", path), "'" + path + "' model_state_dict");
    case CheckpointEntry::ModelEma: {
      // timm's ModelEmaV2 wraps the model as `self.module`, hence the prefix.
      StateDict sd = stateDictFromPickle(entryOf(top, "model_ema_state_dict", path),
                                         "'" + path + "' model_ema_state_dict");
      const std::string prefix = "module.";
      for (auto& nt : sd)
        if (nt.name.compare(0, prefix.size(), prefix) == 0) nt.name.erase(0, prefix.size());
      return sd;
    }
  }
  throw InvalidInputError("unknown checkpoint entry");
}

StateDict loadAveragedStateDict(const std::vector<std::string>& paths, CheckpointEntry entry) {
  if (paths.empty()) throw InvalidInputError("no weights file to average");
  StateDict mean = loadStateDict(paths.front(), entry);
  if (paths.size() == 1) return mean;
  std::unordered_map<std::string, at::Tensor> sum;  // float64 sums: the mean does not depend on the file order
  for (const auto& nt : mean) {
    if (!nt.tensor.is_floating_point())
      throw ModelError("'" + paths.front() + "' key '" + nt.name + "' is not a floating-point tensor");
    sum.emplace(nt.name, nt.tensor.to(at::kDouble));
  }
  for (std::size_t i = 1; i < paths.size(); ++i) {
    const StateDict sd = loadStateDict(paths[i], entry);
    if (sd.size() != mean.size())
      throw ModelError("'" + paths[i] + "' holds " + std::to_string(sd.size()) + " tensors, '" + paths.front() +
                       "' " + std::to_string(mean.size()) + ": not the same network");
    for (const auto& nt : sd) {
      const auto it = sum.find(nt.name);
      if (it == sum.end())
        throw ModelError("'" + paths[i] + "' has key '" + nt.name + "', which '" + paths.front() + "' lacks");
      if (nt.tensor.sizes() != it->second.sizes())
        throw ModelError("'" + paths[i] + "' key '" + nt.name + "' differs in shape from '" + paths.front() + "'");
      if (!nt.tensor.is_floating_point())
        throw ModelError("'" + paths[i] + "' key '" + nt.name + "' is not a floating-point tensor");
      it->second.add_(nt.tensor.to(at::kDouble));
    }
  }
  const double n = static_cast<double>(paths.size());
  for (auto& nt : mean) nt.tensor = sum.at(nt.name).div_(n).to(nt.tensor.scalar_type());
  return mean;
}

PickleValue stateDictToPickle(const StateDict& sd) {
  PickleValue dict = PickleValue::dict(true);
  PickleValue metadata = PickleValue::dict(true);
  std::unordered_set<std::string> names;
  // load_state_dict looks up each module's prefix (without the trailing dot) for its version.
  auto addPrefix = [&](const std::string& prefix) {
    if (metadata.toDict().find(prefix)) return;
    PickleValue version = PickleValue::dict();
    version.toDict().set("version", 1);
    metadata.toDict().set(prefix, version);
  };
  addPrefix("");
  for (const auto& nt : sd) {
    if (!names.insert(nt.name).second) throw InvalidInputError("state dict repeats the key '" + nt.name + "'");
    for (size_t dot = nt.name.find('.'); dot != std::string::npos; dot = nt.name.find('.', dot + 1))
      addPrefix(nt.name.substr(0, dot));
    dict.toDict().set(nt.name, toPickle(nt.tensor));
  }
  dict.toDict().attributes.emplace_back("_metadata", metadata);
  return dict;
}

void saveStateDict(const std::string& path, const StateDict& sd) { io::saveTorchArchive(path, stateDictToPickle(sd)); }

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
