// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// What the pickle reader and writer share: the globals each profile may name (torch's storage classes, numpy's
// dtype codes and functions, the dataset classes) and the nesting bound.
#include <map>
#include <string>

#include <pcl_hfl/exceptions.h>

#include "io/pickle_value.h"

namespace pcl_hfl {
namespace io {

namespace pickle_format {

// Deeper nesting than any checkpoint needs; bounds recursion when writing and when destroying loaded values.
inline constexpr int kMaxDepth = 100;

inline const std::string kOrderedDict = "collections.OrderedDict";
inline const std::string kRebuildTensor = "torch._utils._rebuild_tensor_v2";
inline const std::string kRebuildParameter = "torch._utils._rebuild_parameter";

// The typed storage classes torch.save names in persistent ids.
inline const std::map<std::string, ScalarType>& storageTypes() {
  static const std::map<std::string, ScalarType> types = {
      {"torch.FloatStorage", ScalarType::kFloat32},   {"torch.DoubleStorage", ScalarType::kFloat64},
      {"torch.HalfStorage", ScalarType::kFloat16},    {"torch.BFloat16Storage", ScalarType::kBFloat16},
      {"torch.LongStorage", ScalarType::kInt64},      {"torch.IntStorage", ScalarType::kInt32},
      {"torch.ShortStorage", ScalarType::kInt16},     {"torch.CharStorage", ScalarType::kInt8},
      {"torch.ByteStorage", ScalarType::kUInt8},      {"torch.BoolStorage", ScalarType::kBool}};
  return types;
}

inline std::string storageTypeName(ScalarType dtype) {
  for (const auto& entry : storageTypes())
    if (entry.second == dtype) return entry.first;
  throw InvalidInputError(std::string("cannot save arrays of type ") + toString(dtype));
}

// Which globals a file may name: torch checkpoints and dataset pickles never share one.
enum class Profile { kTorch, kDataset };

inline const std::string kTrainingTuple = "datasets.base_datasets.TrainingTuple";
inline const std::string kNumpyDtype = "numpy.dtype";
// numpy >= 2 moved numpy.core to numpy._core; pickles name whichever module made them.
inline bool isNumpyFrombuffer(const std::string& name) {
  return name == "numpy.core.numeric._frombuffer" || name == "numpy._core.numeric._frombuffer";
}
inline bool isNumpyScalar(const std::string& name) {
  return name == "numpy.core.multiarray.scalar" || name == "numpy._core.multiarray.scalar";
}

// numpy dtype codes (as numpy.dtype's reduce spells them) of the element types an NdArray holds.
inline const std::map<std::string, ScalarType>& numpyTypes() {
  static const std::map<std::string, ScalarType> types = {
      {"f8", ScalarType::kFloat64}, {"f4", ScalarType::kFloat32}, {"f2", ScalarType::kFloat16},
      {"i8", ScalarType::kInt64},   {"i4", ScalarType::kInt32},   {"i2", ScalarType::kInt16},
      {"i1", ScalarType::kInt8},    {"u1", ScalarType::kUInt8},   {"b1", ScalarType::kBool}};
  return types;
}

inline std::string numpyTypeCode(ScalarType dtype) {
  for (const auto& entry : numpyTypes())
    if (entry.second == dtype) return entry.first;
  throw InvalidInputError(std::string("cannot save numpy arrays of type ") + toString(dtype));
}

inline bool isWhitelistedGlobal(const std::string& name, Profile profile) {
  if (profile == Profile::kDataset)
    return name == kTrainingTuple || name == kNumpyDtype || isNumpyFrombuffer(name) || isNumpyScalar(name);
  return name == kOrderedDict || name == kRebuildTensor || name == kRebuildParameter || storageTypes().count(name);
}

}  // namespace pickle_format
}  // namespace io
}  // namespace pcl_hfl
