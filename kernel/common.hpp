// kernel/common.hpp: what every unit of the kernel shares, without Pinocchio: the nanobind
// array types of the arguments and results, the fresh-array helpers, the argument-size check,
// the free-joint sizes and shift_rows (X_PG I_G^-1 without a 6x6 product).

#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>

// every unit the same type casters (the std:: ones all units see alike)
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

namespace nb = nanobind;

using Vec = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Mat = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Out1 = nb::ndarray<nb::numpy, double, nb::ndim<1>>;
using Out2 = nb::ndarray<nb::numpy, double, nb::ndim<2>>;
using Out3 = nb::ndarray<nb::numpy, double, nb::ndim<3>>;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

constexpr int FREE_NQ = 7;  // free joint: position (3) + quaternion (4)
constexpr int FREE_NV = 6;  // free joint: linear (3) + angular (3)

inline double *alloc(size_t n) { return new double[n]; }

inline nb::capsule owner(double *p) {
  return nb::capsule(p, [](void *q) noexcept { delete[] static_cast<double *>(q); });
}

inline Out1 out1(size_t n, double *&p) {
  p = alloc(n);
  return Out1(p, {n}, owner(p));
}

inline Out2 out2(size_t r, size_t c, double *&p) {
  p = alloc(r * c);
  return Out2(p, {r, c}, owner(p));
}

inline void need(size_t got, size_t want, const char *what) {
  if (got != want)
    throw std::invalid_argument(std::string(what) + ": got " + std::to_string(got) +
                                " values, expected " + std::to_string(want));
}

// rmrc._limit in place: qd (n) divided by the largest |qd_i| / qd_max_i where that exceeds 1;
// returns the scale applied (1: none). qd_max empty: no limit.
inline double limit_rates(double *qd, int n, const std::vector<double> &qd_max) {
  if (qd_max.size() != static_cast<size_t>(n)) return 1.0;
  double ratio = 0.0;
  for (int i = 0; i < n; ++i) ratio = std::max(ratio, std::abs(qd[i]) / qd_max[i]);
  if (ratio <= 1.0) return 1.0;
  for (int i = 0; i < n; ++i) qd[i] /= ratio;
  return 1.0 / ratio;
}

// X_PG I_G^-1: the matrix X = [[I, -[r]x], [0, I]] (robot._shift_matrix) times M, in place of
// a 6x6 product: rows 0..2 gain -[r]x times rows 3..5 of M.
inline void shift_rows(const Eigen::Vector3d &r, const Mat6 &M, Mat6 &out) {
  const double x = r[0], y = r[1], z = r[2];
  out = M;
  for (int c = 0; c < 6; ++c) {
    const double m3 = M(3, c), m4 = M(4, c), m5 = M(5, c);
    out(0, c) += z * m4 - y * m5;
    out(1, c) += -z * m3 + x * m5;
    out(2, c) += y * m3 - x * m4;
  }
}
