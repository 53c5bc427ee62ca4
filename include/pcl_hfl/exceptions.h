// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file exceptions.h Typed errors thrown by the pcl_hfl library. Tools turn them into one-line messages. */
#include <stdexcept>
#include <string>

namespace pcl_hfl {

/** Base of every error the library throws. */
class Exception : public std::runtime_error {
 public:
  explicit Exception(const std::string& what) : std::runtime_error(what) {}
};

/** The caller passed something unusable: empty cloud, NaN, depth out of range, bad option value. */
class InvalidInputError : public Exception {
 public:
  using Exception::Exception;
};

/** A file could not be opened, read or written. */
class IOError : public Exception {
 public:
  using Exception::Exception;
};

/** A file was read but its content is not what it claims to be (truncated, corrupt, foreign format). */
class FormatError : public Exception {
 public:
  using Exception::Exception;
};

/** Weights or configuration do not fit the model (missing/unexpected key, shape or dimension mismatch). */
class ModelError : public Exception {
 public:
  using Exception::Exception;
};

}  // namespace pcl_hfl
