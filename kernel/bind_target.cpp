// kernel/bind_target.cpp: a free target's torque-free attitude by classical RK4
// (controller/target_motion.py, rk4_step: the same scalar arithmetic in the same order, so the
// same bits; the Python routine stays the reference and the fallback). Euler's equations
// I w' = -w x (I w) in body axes, q' = q (x) (0, w) / 2, the quaternion renormalised per step.

#include <cmath>

#include "bindings.hpp"
#include "common.hpp"

namespace {

struct Body {
  double J[3][3], I[3][3];  // inertia about the CoM (body axes) [kg m^2] and its inverse

  void rate(const double *y, double *o) const {
    const double qw = y[0], qx = y[1], qy = y[2], qz = y[3], wx = y[4], wy = y[5], wz = y[6];
    const double lx = J[0][0] * wx + J[0][1] * wy + J[0][2] * wz;
    const double ly = J[1][0] * wx + J[1][1] * wy + J[1][2] * wz;
    const double lz = J[2][0] * wx + J[2][1] * wy + J[2][2] * wz;
    const double tx = -(wy * lz - wz * ly), ty = -(wz * lx - wx * lz), tz = -(wx * ly - wy * lx);
    o[0] = 0.5 * (-qx * wx - qy * wy - qz * wz);
    o[1] = 0.5 * (qw * wx + qy * wz - qz * wy);
    o[2] = 0.5 * (qw * wy - qx * wz + qz * wx);
    o[3] = 0.5 * (qw * wz + qx * wy - qy * wx);
    o[4] = I[0][0] * tx + I[0][1] * ty + I[0][2] * tz;
    o[5] = I[1][0] * tx + I[1][1] * ty + I[1][2] * tz;
    o[6] = I[2][0] * tx + I[2][1] * ty + I[2][2] * tz;
  }

  // rk4_step: y (7) in place
  void step(double *y, double h) const {
    double k1[7], k2[7], k3[7], k4[7], t[7];
    rate(y, k1);
    for (int i = 0; i < 7; ++i) t[i] = y[i] + 0.5 * h * k1[i];
    rate(t, k2);
    for (int i = 0; i < 7; ++i) t[i] = y[i] + 0.5 * h * k2[i];
    rate(t, k3);
    for (int i = 0; i < 7; ++i) t[i] = y[i] + h * k3[i];
    rate(t, k4);
    for (int i = 0; i < 7; ++i) y[i] = y[i] + h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    const double nrm = std::sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2] + y[3] * y[3]);
    for (int i = 0; i < 4; ++i) y[i] /= nrm;
  }
};

Body body(const Mat &J, const Mat &Jinv) {
  need(J.shape(0), 3, "J rows"), need(J.shape(1), 3, "J columns");
  need(Jinv.shape(0), 3, "J_inv rows"), need(Jinv.shape(1), 3, "J_inv columns");
  Body b;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) b.J[r][c] = J.data()[3 * r + c], b.I[r][c] = Jinv.data()[3 * r + c];
  return b;
}

// target_motion.rk4_step n times at step h [s] from y (7: q (w, x, y, z), w_body [rad/s])
Out1 torque_free_steps(Mat J, Mat Jinv, Vec y, double h, int n) {
  need(y.shape(0), 7, "y");
  const Body b = body(J, Jinv);
  double *p;
  Out1 out = out1(7, p);
  for (int i = 0; i < 7; ++i) p[i] = y.data()[i];
  for (int s = 0; s < n; ++s) b.step(p, h);
  return out;
}

// target_motion.predict's loop: rows (k, 7) at the times t (k,), y0 at t[0], `substeps` steps
// of (t[k] - t[k-1]) / substeps per interval
Out2 torque_free_predict(Mat J, Mat Jinv, Vec y0, Vec t, int substeps) {
  need(y0.shape(0), 7, "y0");
  const Body b = body(J, Jinv);
  const size_t k = t.shape(0);
  double *p;
  Out2 out = out2(k, 7, p);
  double y[7];
  for (int i = 0; i < 7; ++i) y[i] = y0.data()[i];
  for (size_t r = 0; r < k; ++r) {
    if (r > 0) {
      const double h = (t.data()[r] - t.data()[r - 1]) / substeps;
      for (int s = 0; s < substeps; ++s) b.step(y, h);
    }
    for (int i = 0; i < 7; ++i) p[7 * r + i] = y[i];
  }
  return out;
}

}  // namespace

void bind_target(nb::module_ &m) {
  m.def("torque_free_steps", &torque_free_steps);
  m.def("torque_free_predict", &torque_free_predict);
}
