// kernel/bind_state.cpp: state_from_mj, MuJoCo's qpos/qvel as freefloat's state tuple
// (controller/conventions.py, state_from_mj); state_tuple is also the compiled loop's
// (loop.hpp) for the Python ticks.

#include <string>

#include "bindings.hpp"
#include "common.hpp"
#include "state.hpp"

// conventions.state_from_mj, the same arithmetic (quat_rotate: w_world = R(q) w_body):
// (p_world_base, quat_world_base (w, x, y, z), v_world_base, w_world_base, q, qd) from MuJoCo's
// qpos (7 + n) and qvel (6 + n), each a fresh array.
nb::tuple state_tuple(const double *x, const double *v, size_t nq, size_t nv) {
  if (nq < FREE_NQ || nv < FREE_NV || nq - FREE_NQ != nv - FREE_NV)
    throw std::invalid_argument("qpos (7 + n) and qvel (6 + n) do not match a free base and n "
                                "joints: got " + std::to_string(nq) + ", " + std::to_string(nv));
  const size_t n = nq - FREE_NQ;
  double *pp, *pq, *pv, *pw, *pj, *pd;
  Out1 p = out1(3, pp), quat = out1(4, pq), vb = out1(3, pv), wb = out1(3, pw), q = out1(n, pj),
       qd = out1(n, pd);
  for (int i = 0; i < 3; ++i) pp[i] = x[i], pv[i] = v[i];
  for (int i = 0; i < 4; ++i) pq[i] = x[3 + i];
  for (size_t i = 0; i < n; ++i) pj[i] = x[FREE_NQ + i], pd[i] = v[FREE_NV + i];
  world_angular_velocity(x, v, pw);
  return nb::make_tuple(p, quat, vb, wb, q, qd);
}

namespace {

nb::tuple state_from_mj(Vec qpos, Vec qvel) {
  return state_tuple(qpos.data(), qvel.data(), qpos.shape(0), qvel.shape(0));
}

}  // namespace

void bind_state(nb::module_ &m) { m.def("state_from_mj", &state_from_mj); }
