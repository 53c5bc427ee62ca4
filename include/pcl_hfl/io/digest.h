#pragma once
/** \file digest.h Content digests that identify configs and weights in descriptor files (not a security hash). */
#include <string>

namespace pcl_hfl {
namespace io {

/** 64-bit FNV-1a of \p bytes as 16 lowercase hex digits. */
std::string digestHex(const std::string& bytes);

/** digestHex of a file's content. \throws IOError. */
std::string digestFileHex(const std::string& path);

}  // namespace io
}  // namespace pcl_hfl
