// kernel/pybuf.hpp: array arguments read through the buffer protocol, for the calls whose
// fixed cost matters (Kernel::generalized_jacobian).
//
// nanobind's nb::ndarray import calls the argument's __dlpack__ and wraps the capsule it gets
// (measured ~0.2-0.3 us per argument on this machine); PyObject_GetBuffer on a numpy array
// costs a fraction of that.

#pragma once

#include <cstddef>

#include <nanobind/nanobind.h>

namespace freefloat {

// A read-only view of a 1-D float64 C-contiguous array (numpy's, or any buffer exporter's) for
// the duration of a call. Anything else (a list, another dtype, a strided view, more
// dimensions) raises TypeError, as an nb::ndarray<const double, nb::ndim<1>, nb::c_contig>
// argument does: the Python callers fall back to their own path on TypeError.
class ArgVec {
 public:
  explicit ArgVec(nanobind::handle h) {
    if (PyObject_GetBuffer(h.ptr(), &view_, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) {
      PyErr_Clear();
      throw nanobind::type_error("expected a 1-D float64 C-contiguous array");
    }
    const char *f = view_.format;
    const bool f64 = f && ((f[0] == 'd' && f[1] == 0) ||
                           ((f[0] == '<' || f[0] == '=' || f[0] == '@') && f[1] == 'd' &&
                            f[2] == 0));  // x86-64: little-endian native doubles
    if (view_.ndim != 1 || view_.itemsize != 8 || !f64) {
      PyBuffer_Release(&view_);
      throw nanobind::type_error("expected a 1-D float64 C-contiguous array");
    }
  }
  ~ArgVec() { PyBuffer_Release(&view_); }
  ArgVec(const ArgVec &) = delete;
  ArgVec &operator=(const ArgVec &) = delete;

  size_t shape(int) const { return static_cast<size_t>(view_.shape[0]); }
  const double *data() const { return static_cast<const double *>(view_.buf); }

 private:
  Py_buffer view_;
};

}  // namespace freefloat
