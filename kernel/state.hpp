// kernel/state.hpp: MuJoCo's state as freefloat's state tuple (conventions.state_from_mj), for
// state_from_mj (bind_state.cpp) and the compiled loop's Python ticks (loop.hpp).

#pragma once

#include <cstddef>

#include <nanobind/nanobind.h>

// (p_world_base, quat_world_base (w, x, y, z), v_world_base, w_world_base, q, qd) from MuJoCo's
// qpos (7 + n) and qvel (6 + n), each a fresh array (bind_state.cpp).
nanobind::tuple state_tuple(const double *x, const double *v, size_t nq, size_t nv);
