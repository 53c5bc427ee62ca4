// SPDX-License-Identifier: BSD-3-Clause
// The BLAS and LAPACK routines that Debian's static libfaiss.a calls, forwarded to the system's libraries loaded on
// first use. pcl_hfl_core links no BLAS (src/threading.cpp loads it when exact search first needs it), so that
// processes that never search, the describing tools above all, never start OpenBLAS's thread pool; linking FAISS's
// dependencies directly would undo that for every program. Hidden: the archive's objects bind to these inside this
// library, and other libraries of the process (LibTorch's BLAS calls) never see them.
#include <dlfcn.h>

#include <atomic>
#include <mutex>
#include <stdexcept>
#include <string>

#include "threading_listeners.h"

namespace {

void* lapackLibrary() {
  static void* handle = nullptr;
  static std::once_flag once;
  std::call_once(once, [] {
    pcl_hfl::detail::blas();  // the BLAS first, with the thread count the library set
    // liblapack.so.3 is the system's LAPACK (Debian's alternatives: OpenBLAS's, which also holds the BLAS).
    handle = dlopen("liblapack.so.3", RTLD_NOW | RTLD_GLOBAL);
    if (!handle) throw std::runtime_error(std::string("no LAPACK library (liblapack.so.3): ") + dlerror());
  });
  return handle;
}

// Every argument of a Fortran routine is a pointer; the return value of the subroutines is unused.
template <typename... Args>
int forward(std::atomic<void*>& slot, const char* name, Args... args) {
  void* f = slot.load(std::memory_order_acquire);
  if (!f) {
    f = dlsym(lapackLibrary(), name);
    if (!f) throw std::runtime_error(std::string("the system's LAPACK lacks ") + name);
    slot.store(f, std::memory_order_release);
  }
  return reinterpret_cast<int (*)(Args...)>(f)(args...);
}

using P = void*;

}  // namespace

#define PCL_HFL_FORWARD(name, params, args)    \
  extern "C" __attribute__((visibility("hidden"))) int name params { \
    static std::atomic<void*> slot{nullptr};   \
    return forward(slot, #name, PCL_HFL_UNPAREN args); \
  }
#define PCL_HFL_UNPAREN(...) __VA_ARGS__

PCL_HFL_FORWARD(sgemm_, (P a, P b, P c, P d, P e, P f, P g, P h, P i, P j, P k, P l, P m),
                (a, b, c, d, e, f, g, h, i, j, k, l, m))
PCL_HFL_FORWARD(dgemm_, (P a, P b, P c, P d, P e, P f, P g, P h, P i, P j, P k, P l, P m),
                (a, b, c, d, e, f, g, h, i, j, k, l, m))
PCL_HFL_FORWARD(ssyrk_, (P a, P b, P c, P d, P e, P f, P g, P h, P i, P j), (a, b, c, d, e, f, g, h, i, j))
PCL_HFL_FORWARD(sgesvd_, (P a, P b, P c, P d, P e, P f, P g, P h, P i, P j, P k, P l, P m, P n),
                (a, b, c, d, e, f, g, h, i, j, k, l, m, n))
PCL_HFL_FORWARD(dgesvd_, (P a, P b, P c, P d, P e, P f, P g, P h, P i, P j, P k, P l, P m, P n),
                (a, b, c, d, e, f, g, h, i, j, k, l, m, n))
PCL_HFL_FORWARD(sgelsd_, (P a, P b, P c, P d, P e, P f, P g, P h, P i, P j, P k, P l, P m, P n),
                (a, b, c, d, e, f, g, h, i, j, k, l, m, n))
PCL_HFL_FORWARD(sgeqrf_, (P a, P b, P c, P d, P e, P f, P g, P h), (a, b, c, d, e, f, g, h))
PCL_HFL_FORWARD(sorgqr_, (P a, P b, P c, P d, P e, P f, P g, P h, P i), (a, b, c, d, e, f, g, h, i))
PCL_HFL_FORWARD(sgetrf_, (P a, P b, P c, P d, P e, P f), (a, b, c, d, e, f))
PCL_HFL_FORWARD(dgetrf_, (P a, P b, P c, P d, P e, P f), (a, b, c, d, e, f))
PCL_HFL_FORWARD(sgetri_, (P a, P b, P c, P d, P e, P f, P g), (a, b, c, d, e, f, g))
PCL_HFL_FORWARD(dgetri_, (P a, P b, P c, P d, P e, P f, P g), (a, b, c, d, e, f, g))
PCL_HFL_FORWARD(dsyev_, (P a, P b, P c, P d, P e, P f, P g, P h, P i), (a, b, c, d, e, f, g, h, i))
