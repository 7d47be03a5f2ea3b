// kernel/bind_samples.cpp: MuJoCo's read-outs at a run's recorded states in one crossing
// (validation/analysis/samples.py, Analysis._mujoco_samples, is the reference and the fallback;
// mujoco_maps: the site Jacobian and momentum matrix per state that
// validation/checks/controller.py's jstar_errors compares J* with; compiled only with
// FREEFLOAT_WITH_MUJOCO).
//
// Per sample the same MuJoCo calls in the same order on the same scratch mjData as the Python
// loop (qpos and qvel written, mj_kinematics, mj_comPos, mj_comVel, mj_subtreeVel, then
// mj_objectVelocity of the end-effector site and of the base body in world axes), and the same
// fields copied out: the same functions on the same data, so the same bits
// (tests/kernel/test_kernel_analysis.py compares them). MuJoCo is the library the `mujoco`
// Python package loaded (kernel/mjlib.hpp, as kernel/loop.hpp),
// on the mjModel/mjData that the Python bindings own; a library of another version than the
// headers' is refused (RuntimeError: Python runs its own loop).

#ifdef FREEFLOAT_WITH_MUJOCO

#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>

#include <mujoco/mujoco.h>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>

#include "bindings.hpp"
#include "mjlib.hpp"

namespace nb = nanobind;

namespace {

using In2 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Out2 = nb::ndarray<double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

struct Api {
  void (*kinematics)(const mjModel *, mjData *) = nullptr;
  void (*com_pos)(const mjModel *, mjData *) = nullptr;
  void (*com_vel)(const mjModel *, mjData *) = nullptr;
  void (*subtree_vel)(const mjModel *, mjData *) = nullptr;
  void (*object_velocity)(const mjModel *, const mjData *, int, int, mjtNum *, int) = nullptr;
  void (*jac_site)(const mjModel *, const mjData *, mjtNum *, mjtNum *, int) = nullptr;
  void (*jac_subtree_com)(const mjModel *, mjData *, mjtNum *, int) = nullptr;
  void (*angmom_mat)(const mjModel *, mjData *, mjtNum *, int) = nullptr;
};

Api load(const std::string &path) {
  void *lib = ffmj::open_loaded(path);
  Api a;
  ffmj::bind(lib, "mj_kinematics", a.kinematics, path);
  ffmj::bind(lib, "mj_comPos", a.com_pos, path);
  ffmj::bind(lib, "mj_comVel", a.com_vel, path);
  ffmj::bind(lib, "mj_subtreeVel", a.subtree_vel, path);
  ffmj::bind(lib, "mj_objectVelocity", a.object_velocity, path);
  ffmj::bind(lib, "mj_jacSite", a.jac_site, path);
  ffmj::bind(lib, "mj_jacSubtreeCom", a.jac_subtree_com, path);
  ffmj::bind(lib, "mj_angmomMat", a.angmom_mat, path);
  dlclose(lib);
  return a;
}

void need(const Out2 &x, size_t rows, size_t cols, const char *what) {
  if (x.shape(0) != rows || x.shape(1) != cols)
    throw std::invalid_argument(std::string(what) + ": expected (" + std::to_string(rows) +
                                ", " + std::to_string(cols) + ")");
}

// Into the outputs (one row per sample of qpos (k, nq), qvel (k, nv)): the root's subtree
// linear velocity, angular momentum and CoM (k, 3); MuJoCo's [w; v] of the site `sid` and of
// the body `bid` (k, 6); every site's position (k, 3 nsite); the site's xmat (k, 9) where
// `orient` (else 0 rows); every body's xpos (k, 3 nbody), xquat (k, 4 nbody); the body's
// xipos (k, 3).
const Api &api_of(const std::string &lib) {
  static std::string loaded;
  static Api api;
  if (loaded != lib) api = load(lib), loaded = lib;
  return api;
}

void mujoco_samples(uintptr_t m_addr, uintptr_t d_addr, const std::string &lib, In2 qpos,
                    In2 qvel, int sid, int bid, int root, bool orient, Out2 lin, Out2 ang,
                    Out2 com, Out2 res_site, Out2 res_body, Out2 site_pos, Out2 ee_mat,
                    Out2 xpos, Out2 xquat, Out2 xipos) {
  const Api &api = api_of(lib);
  const mjModel *m = reinterpret_cast<const mjModel *>(m_addr);
  mjData *d = reinterpret_cast<mjData *>(d_addr);
  const size_t k = qpos.shape(0), nq = static_cast<size_t>(m->nq),
               nv = static_cast<size_t>(m->nv);
  if (qpos.shape(1) != nq || qvel.shape(0) != k || qvel.shape(1) != nv)
    throw std::invalid_argument("qpos (k, nq) and qvel (k, nv) of the model");
  if (sid < 0 || sid >= m->nsite || bid < 0 || bid >= m->nbody || root < 0 || root >= m->nbody)
    throw std::invalid_argument("site or body id out of the model");
  const size_t nsite = static_cast<size_t>(m->nsite), nbody = static_cast<size_t>(m->nbody);
  need(lin, k, 3, "lin"), need(ang, k, 3, "ang"), need(com, k, 3, "com");
  need(res_site, k, 6, "res_site"), need(res_body, k, 6, "res_body");
  need(site_pos, k, 3 * nsite, "site_pos"), need(ee_mat, orient ? k : 0, 9, "ee_mat");
  need(xpos, k, 3 * nbody, "xpos"), need(xquat, k, 4 * nbody, "xquat");
  need(xipos, k, 3, "xipos");
  const size_t B = sizeof(mjtNum);
  for (size_t i = 0; i < k; ++i) {
    std::memcpy(d->qpos, qpos.data() + i * nq, nq * B);
    std::memcpy(d->qvel, qvel.data() + i * nv, nv * B);
    api.kinematics(m, d);
    api.com_pos(m, d);
    api.com_vel(m, d);
    api.subtree_vel(m, d);  // subtree_linvel/angmom: not filled by mj_forward/mj_step
    api.object_velocity(m, d, mjOBJ_SITE, sid, res_site.data() + 6 * i, 0);
    api.object_velocity(m, d, mjOBJ_BODY, bid, res_body.data() + 6 * i, 0);
    std::memcpy(lin.data() + 3 * i, d->subtree_linvel + 3 * root, 3 * B);
    std::memcpy(ang.data() + 3 * i, d->subtree_angmom + 3 * root, 3 * B);
    std::memcpy(com.data() + 3 * i, d->subtree_com + 3 * root, 3 * B);
    std::memcpy(site_pos.data() + 3 * nsite * i, d->site_xpos, 3 * nsite * B);
    std::memcpy(xpos.data() + 3 * nbody * i, d->xpos, 3 * nbody * B);
    std::memcpy(xquat.data() + 4 * nbody * i, d->xquat, 4 * nbody * B);
    std::memcpy(xipos.data() + 3 * i, d->xipos + 3 * bid, 3 * B);
    if (orient) std::memcpy(ee_mat.data() + 9 * i, d->site_xmat + 9 * sid, 9 * B);
  }
}

// Into J (k, 6 nv) and A (k, 6 nv), per configuration of qpos (k, nq), as
// validation/checks/controller.py's jstar_errors reads them one by one (mj_kinematics,
// mj_comPos, then mj_adapter.site_jacobian: mj_jacSite [jacp; jacr] of the site `sid`, and
// mj_adapter.momentum_matrix: mj_jacSubtreeCom of the world body times the total mass, then
// mj_angmomMat), row-major (6, nv) blocks acting on MuJoCo's qvel.
void mujoco_maps(uintptr_t m_addr, uintptr_t d_addr, const std::string &lib, In2 qpos, int sid,
                 Out2 J, Out2 A) {
  const Api &api = api_of(lib);
  const mjModel *m = reinterpret_cast<const mjModel *>(m_addr);
  mjData *d = reinterpret_cast<mjData *>(d_addr);
  const size_t k = qpos.shape(0), nq = static_cast<size_t>(m->nq),
               nv = static_cast<size_t>(m->nv);
  if (qpos.shape(1) != nq) throw std::invalid_argument("qpos (k, nq) of the model");
  if (sid < 0 || sid >= m->nsite) throw std::invalid_argument("site id out of the model");
  need(J, k, 6 * nv, "J"), need(A, k, 6 * nv, "A");
  const mjtNum mass = m->body_subtreemass[0];
  for (size_t i = 0; i < k; ++i) {
    std::memcpy(d->qpos, qpos.data() + i * nq, nq * sizeof(mjtNum));
    api.kinematics(m, d);
    api.com_pos(m, d);
    mjtNum *Ji = J.data() + 6 * nv * i, *Ai = A.data() + 6 * nv * i;
    api.jac_site(m, d, Ji, Ji + 3 * nv, sid);
    api.jac_subtree_com(m, d, Ai, 0);
    for (size_t c = 0; c < 3 * nv; ++c) Ai[c] *= mass;
    api.angmom_mat(m, d, Ai + 3 * nv, 0);
  }
}

}  // namespace

void bind_samples(nb::module_ &m) {
  m.def("mujoco_samples", &mujoco_samples);
  m.def("mujoco_maps", &mujoco_maps);
}

#endif  // FREEFLOAT_WITH_MUJOCO
