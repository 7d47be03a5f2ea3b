// kernel/mjlib.hpp: the libmujoco that the `mujoco` Python package loaded, opened again by its
// path (dlopen RTLD_NOLOAD: never a second copy, so one set of MuJoCo's globals and the warning
// handler Python installed stays in force), for the kernel parts that call MuJoCo on the
// bindings' mjModel/mjData: the closed loop (loop.hpp) and the after-loop read-outs
// (bind_samples.cpp). The struct layout comes from the headers of the mujoco wheel the kernel
// was built against, so a library of another version is refused (Python falls back to its
// own routes).
#pragma once

#include <dlfcn.h>

#include <stdexcept>
#include <string>

#include <mujoco/mujoco.h>

namespace ffmj {

// f = the function `name` of the open library `lib` (at `path`, for the message).
template <typename F>
void bind(void *lib, const char *name, F &f, const std::string &path) {
  void *s = dlsym(lib, name);
  if (!s) throw std::runtime_error(std::string(name) + " not found in " + path);
  f = reinterpret_cast<F>(s);
}

// A handle of the already loaded libmujoco at `path`, of the headers' version; the caller binds
// its functions and then dlcloses it (balancing this dlopen: the library stays loaded, the
// bindings hold it).
inline void *open_loaded(const std::string &path) {
  void *lib = dlopen(path.c_str(), RTLD_NOW | RTLD_NOLOAD);
  if (!lib)
    throw std::runtime_error(path + " is not loaded in this process (import mujoco first): " +
                             std::string(dlerror() ? dlerror() : ""));
  int (*version)() = nullptr;
  bind(lib, "mj_version", version, path);
  if (version() != mjVERSION_HEADER) {
    const int v = version();
    dlclose(lib);
    throw std::runtime_error("the loaded MuJoCo is version " + std::to_string(v) +
                             ", the kernel was built against " +
                             std::to_string(mjVERSION_HEADER) +
                             ": reinstall freefloat (pip install -e .) to rebuild it");
  }
  return lib;
}

}  // namespace ffmj
