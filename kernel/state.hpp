// kernel/state.hpp: MuJoCo's state as freefloat's state tuple (conventions.state_from_mj), for
// state_from_mj (bind_state.cpp) and the compiled loop's Python ticks (loop.hpp).

#pragma once

#include <cstddef>

#include <nanobind/nanobind.h>

// (p_world_base, quat_world_base (w, x, y, z), v_world_base, w_world_base, q, qd) from MuJoCo's
// qpos (7 + n) and qvel (6 + n), each a fresh array (bind_state.cpp).
nanobind::tuple state_tuple(const double *x, const double *v, size_t nq, size_t nv);

// w_world_base [rad/s] from MuJoCo's free-joint qpos (x: its quaternion at x[3..6]) and qvel
// (v: the body-frame angular velocity at v[3..5]): conventions.quat_rotate's arithmetic, the one
// conversion of state_tuple and of the compiled loop's C ABI ticks (tick_controller.hpp).
inline void world_angular_velocity(const double *x, const double *v, double *out) {
  const double w = x[3], qx = x[4], qy = x[5], qz = x[6], a = v[3], b = v[4], c = v[5];
  const double tx = 2 * (qy * c - qz * b), ty = 2 * (qz * a - qx * c), tz = 2 * (qx * b - qy * a);
  out[0] = a + w * tx + qy * tz - qz * ty;
  out[1] = b + w * ty + qz * tx - qx * tz;
  out[2] = c + w * tz + qx * ty - qy * tx;
}
