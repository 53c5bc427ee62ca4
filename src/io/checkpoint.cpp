#include "io/checkpoint.h"

#include <unordered_set>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace io {

namespace {

bool isStateDict(const PickleValue& v) {
  if (!v.isDict()) return false;
  for (const auto& item : v.toDict().items())
    if (!item.first.isString() || !item.second.isTensor()) return false;
  return true;
}

const PickleValue& entryOf(const PickleValue& top, const std::string& key, const std::string& path) {
  const PickleValue* v = top.isDict() ? top.toDict().find(key) : nullptr;
  if (!v) throw FormatError("'" + path + "' has no '" + key + "' entry");
  return *v;
}

}  // namespace

StateDict stateDictFromPickle(const PickleValue& v, const std::string& what) {
  if (!v.isDict()) throw FormatError(what + " is a " + PickleValue::kindName(v.kind()) + ", not a state dict");
  StateDict sd;
  sd.reserve(v.toDict().size());
  for (const auto& item : v.toDict().items()) {
    if (!item.first.isString()) throw FormatError(what + " has a non-string key");
    if (!item.second.isTensor())
      throw FormatError(what + " maps '" + item.first.toString() + "' to a " +
                        PickleValue::kindName(item.second.kind()) + ", not a tensor");
    sd.push_back({item.first.toString(), item.second.toTensor()});
  }
  return sd;
}

StateDict loadStateDict(const std::string& path, CheckpointEntry entry) {
  const PickleValue top = loadPickleFile(path);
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
    dict.toDict().set(nt.name, nt.tensor);
  }
  dict.toDict().attributes.emplace_back("_metadata", metadata);
  return dict;
}

void saveStateDict(const std::string& path, const StateDict& sd) { savePickleFile(path, stateDictToPickle(sd)); }

void saveTrainingCheckpoint(const std::string& path, int64_t epoch, const StateDict& model,
                            const std::vector<std::pair<std::string, PickleValue>>& extra) {
  PickleValue top = PickleValue::dict();
  top.toDict().set("epoch", epoch);
  top.toDict().set("model_state_dict", stateDictToPickle(model));
  for (const auto& entry : extra) {
    if (top.toDict().find(entry.first)) throw InvalidInputError("checkpoint entry '" + entry.first + "' repeated");
    top.toDict().set(entry.first, entry.second);
  }
  savePickleFile(path, top);
}

}  // namespace io
}  // namespace pcl_hfl
