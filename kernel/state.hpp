// kernel/state.hpp: MuJoCo's state as freefloat's state tuple (conventions.state_from_mj), for
// state_from_mj (bind_state.cpp) and the compiled loop's Python ticks (loop.hpp).

#pragma once

#include <cstddef>

#include <nanobind/nanobind.h>

// (p_world_base, quat_world_base (w, x, y, z), v_world_base, w_world_base, q, qd) from MuJoCo's
// qpos (7 + n) and qvel (6 + n), each a fresh array (bind_state.cpp).
nanobind::tuple state_tuple(const double *x, const double *v, size_t nq, size_t nv);

// conventions.quat_rotate: R(q) v = v + w t + u x t, t = 2 u x v (q = (w, u), u = (x, y, z));
// also the batch analysis's (analysis.hpp).
inline void quat_rotate(const double *q, const double *v, double *out) {
  const double w = q[0], x = q[1], y = q[2], z = q[3], a = v[0], b = v[1], c = v[2];
  const double tx = 2 * (y * c - z * b), ty = 2 * (z * a - x * c), tz = 2 * (x * b - y * a);
  out[0] = a + w * tx + y * tz - z * ty;
  out[1] = b + w * ty + z * tx - x * tz;
  out[2] = c + w * tz + x * ty - y * tx;
}

// w_world_base [rad/s] from MuJoCo's free-joint qpos (x: its quaternion at x[3..6]) and qvel
// (v: the body-frame angular velocity at v[3..5]): the one conversion of state_tuple and of the
// compiled loop's ticks (tick_controller.hpp, loop.hpp).
inline void world_angular_velocity(const double *x, const double *v, double *out) {
  quat_rotate(x + 3, v + 3, out);
}
