// kernel/kernel_model.cpp: the members of class Kernel (kernel_model.hpp): the
// pinocchio::Model built from what the Python side already parsed from the one MJCF file, J*,
// the task terms, the RMRC tick, the batch of momentum-model maps and the comparison routes.
//
// The model is built from the joint types, axes, placements, inertias, frames of the pin.Model
// the Python side made: no pinocchio/parsers/* include (the pin wheel ships no urdfdom headers
// and mjcf.hpp includes urdf.hpp). tests/kernel/test_kernel.py proves the model agrees with the Python
// one (J*, centroidal map, CoM) to 1e-14 on random states.
//
// Every formula mirrors one Python routine, named at each function (controller/robot.py,
// controller/rmrc.py); the Python routines stay the reference and the fallback.

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

#include "pinocchio/algorithm/centroidal.hpp"
#include "pinocchio/algorithm/frames.hpp"

#include "kernel_model.hpp"
#include "pybuf.hpp"

// mid/largest eigenvalue ratio below which the closed form loses digits (rmrc._TRIG_RELIABLE)
constexpr double TRIG_RELIABLE = 1e-3;

namespace {

pin::SE3 se3_from(const double *T) {  // 4x4 homogeneous matrix, row-major
  pin::SE3::Matrix3 R;
  pin::SE3::Vector3 p;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) R(i, j) = T[4 * i + j];
    p[i] = T[4 * i + 3];
  }
  return pin::SE3(R, p);
}

pin::JointModel joint_from(const std::string &type, const double *axis) {
  const Eigen::Vector3d a(axis[0], axis[1], axis[2]);
  if (type == "JointModelFreeFlyer") return pin::JointModelFreeFlyer();
  if (type == "JointModelRX") return pin::JointModelRX();
  if (type == "JointModelRY") return pin::JointModelRY();
  if (type == "JointModelRZ") return pin::JointModelRZ();
  if (type == "JointModelRevoluteUnaligned") return pin::JointModelRevoluteUnaligned(a);
  if (type == "JointModelPX") return pin::JointModelPX();
  if (type == "JointModelPY") return pin::JointModelPY();
  if (type == "JointModelPZ") return pin::JointModelPZ();
  if (type == "JointModelPrismaticUnaligned") return pin::JointModelPrismaticUnaligned(a);
  throw std::invalid_argument("joint type " + type + " is not covered by the kernel");
}

}  // namespace

Kernel::Kernel(const std::vector<std::string> &types, const std::vector<int> &parents,
               Mat placements, Mat axes, Vec masses, Mat levers, Mat inertias,
               const std::vector<std::string> &names, const std::vector<std::string> &frame_names,
               const std::vector<int> &frame_parents, Mat frame_placements,
               const std::string &ee_frame) {
  const size_t nj = types.size();
  need(parents.size(), nj, "parents");
  need(placements.shape(0), nj, "placements");
  need(axes.shape(0), nj, "axes");
  need(masses.shape(0), nj, "masses");
  need(levers.shape(0), nj, "levers");
  need(inertias.shape(0), nj, "inertias");
  need(names.size(), nj, "names");
  need(frame_parents.size(), frame_names.size(), "frame parents");
  need(frame_placements.shape(0), frame_names.size(), "frame placements");
  if (nj < 1 || types[0] != "JointModelFreeFlyer")
    throw std::invalid_argument("the root joint is not a free joint");
  for (size_t j = 0; j < nj; ++j) {
    const pin::JointIndex id = model_.addJoint(
        static_cast<pin::JointIndex>(parents[j]), joint_from(types[j], axes.data() + 3 * j),
        se3_from(placements.data() + 16 * j), names[j]);
    const double *I = inertias.data() + 9 * j, *c = levers.data() + 3 * j;
    Eigen::Matrix3d Im;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) Im(a, b) = I[3 * a + b];
    // assigned, not appended: the exact values of the Python model (appendBodyToJoint adds
    // the body to the zero inertia, which is not guaranteed bit-exact)
    model_.inertias[id] = pin::Inertia(masses.data()[j], Eigen::Vector3d(c[0], c[1], c[2]),
                                       pin::Symmetric3(Im));
  }
  ee_ = 0;
  for (size_t f = 0; f < frame_names.size(); ++f) {
    const pin::FrameIndex fid = model_.addFrame(
        pin::Frame(frame_names[f], static_cast<pin::JointIndex>(frame_parents[f]), 0,
                   se3_from(frame_placements.data() + 16 * f), pin::OP_FRAME),
        false);
    if (frame_names[f] == ee_frame) ee_ = fid;
  }
  if (ee_ == 0) throw std::invalid_argument("end-effector frame " + ee_frame + " not given");
  model_.gravity.setZero();
  if (model_.nq - FREE_NQ != model_.nv - FREE_NV)
    throw std::invalid_argument("a joint with nq != nv is not covered by the kernel");
  n_ = model_.nv - FREE_NV;
  data_ = pin::Data(model_);
  q_ = pin::neutral(model_);
  v_ = Eigen::VectorXd::Zero(model_.nv);
  J_ = pin::Data::Matrix6x::Zero(6, model_.nv);
  Jstar_.resize(6, n_);
  rec_.init(model_, ee_);  // the lean recursion of j_star() (kernel/jstar.hpp)
  np_empty_ = nb::module_::import_("numpy").attr("empty");  // copy_jstar's allocator
  shape6_ = nb::make_tuple(6, n_);
}

int Kernel::frame_id(const std::string &name) const {
  if (!model_.existFrame(name)) throw std::invalid_argument("no frame " + name);
  return static_cast<int>(model_.getFrameId(name));
}

// J* at pin q (robot.FreeFloatingRobot._j_star): J* = J_m - X_eeG I_G^-1 A_m, with Me_ the
// momentum -> rigid ee twist map (used by the drift term), by the lean recursion of
// kernel/jstar.hpp. Needs q_ set. Sets Jstar_, Me_ and data_.oMf[ee_] (the ee pose that
// rmrc_command and task_terms read), as j_star_ccrba() does; no other member of data_.
void Kernel::j_star() {
  rec_.run(q_.data(), true);
  rec_.j_star(Jstar_.data());
  shift_rows(rec_.p_ee_rel - rec_.com_rel, rec_.Ig_inverse(), Me_);
  data_.oMf[ee_] = pin::SE3(rec_.R_ee, rec_.origin + rec_.p_ee_rel);
}

// The same outputs by Pinocchio's generic algorithms (ccrba, getFrameJacobian,
// Inertia::inverse): the reference route of j_star(), kept for the comparison tests
// (j_star_routes). Also fills data_ (Ag, Ig, com, oMi, J) as ccrba does.
void Kernel::j_star_ccrba() {
  pin::ccrba(model_, data_, q_, v_);
  J_.setZero();
  pin::getFrameJacobian(model_, data_, ee_, pin::LOCAL_WORLD_ALIGNED, J_);  // places oMf[ee_]
  const Mat6 Iginv = data_.Ig.inverse();
  shift_rows(data_.oMf[ee_].translation() - data_.com[0], Iginv, Me_);
  Jstar_.noalias() = J_.rightCols(n_);
  Jstar_.noalias() -= Me_ * data_.Ag.rightCols(n_);
}

void Kernel::set_q(const double *p_base, const double *quat_wxyz, const double *q) {
  if (p_base)
    for (int i = 0; i < 3; ++i) q_[i] = p_base[i];
  else
    q_.head<3>().setZero();
  q_[3] = quat_wxyz[1];
  q_[4] = quat_wxyz[2];
  q_[5] = quat_wxyz[3];
  q_[6] = quat_wxyz[0];
  for (int i = 0; i < n_; ++i) q_[FREE_NQ + i] = q[i];
}

// J*'s first `rows` rows as a fresh numpy array (rows, n), made by numpy.empty (cached, with
// its shape) and filled through the buffer protocol: about half the cost of exporting an
// nb::ndarray (a capsule, a wrapper object and a call of numpy.asarray on it).
nb::object Kernel::copy_jstar(int rows) {
  nb::object a = np_empty_(rows == 6 ? shape6_ : nb::make_tuple(rows, n_));
  Py_buffer v;
  if (PyObject_GetBuffer(a.ptr(), &v, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) != 0)
    throw nb::python_error();
  Eigen::Map<RowMat>{static_cast<double *>(v.buf), rows, n_} = Jstar_.topRows(rows);
  PyBuffer_Release(&v);
  return a;
}

// FreeFloatingRobot.generalized_jacobian: J* (6, n) at zero momentum (position-invariant).
// The arguments are read through the buffer protocol (kernel/pybuf.hpp: TypeError for
// anything but 1-D float64 C-contiguous arrays, as an nb::ndarray argument).
nb::object Kernel::generalized_jacobian(nb::handle quat_arg, nb::handle q_arg) {
  const freefloat::ArgVec quat_wxyz(quat_arg), q(q_arg);
  need(quat_wxyz.shape(0), 4, "quat_wxyz");
  need(q.shape(0), n_, "q");
  set_q(nullptr, quat_wxyz.data(), q.data());
  j_star();
  return copy_jstar(6);
}

// FreeFloatingRobot.task_terms: (J* (6, n), ee_drift (6,), p_world_ee, R_world_ee).
nb::tuple Kernel::task_terms(Vec p_base, Vec quat_wxyz, Vec q, Vec momentum) {
  need(p_base.shape(0), 3, "p_base");
  need(quat_wxyz.shape(0), 4, "quat_wxyz");
  need(q.shape(0), n_, "q");
  need(momentum.shape(0), 6, "momentum");
  set_q(p_base.data(), quat_wxyz.data(), q.data());
  j_star();
  double *pd, *pp, *pr;
  Out1 drift = out1(6, pd), pee = out1(3, pp);
  Out2 Ree = out2(3, 3, pr);
  const Eigen::Map<const Vec6> h(momentum.data());
  Eigen::Map<Vec6> drift_v(pd);
  drift_v = h.isZero(0) ? Vec6::Zero().eval() : (Me_ * h).eval();
  Eigen::Map<Eigen::Vector3d> pee_v(pp);
  pee_v = data_.oMf[ee_].translation();
  Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> Ree_v(pr);
  Ree_v = data_.oMf[ee_].rotation();
  return nb::make_tuple(copy_jstar(6), drift, pee, Ree);
}

// The lean path of ResolvedRateController.command (GjmRmrc, no null space, known momentum)
// from MuJoCo's qpos (the state conversion of conventions.state_from_mj: only the pose is
// used): J*, drift, task error, DLS (DampedInverse.solve), rate limit (rmrc._limit).
// rows: 2 (planar), 3 (position) or 6 (pose; R_des row-major 3x3 (9,), w_des (3,); either
// empty when the reference gives none).
// Returns (qd (n,), sigma_min, damping_sq, scale).
nb::tuple Kernel::rmrc_command(Vec qpos, Vec p_des, Vec v_des, Vec R_des, Vec w_des,
                               Vec momentum, int rows, double gain_position,
                               double gain_orientation, double sigma_threshold,
                               double damping_max, Vec qd_max) {
  need(qpos.shape(0), model_.nq, "qpos");
  need(momentum.shape(0), 6, "momentum");
  need(p_des.shape(0), 3, "p_des");
  need(v_des.shape(0), 3, "v_des");
  if (R_des.shape(0) != 0) need(R_des.shape(0), 9, "R_des");
  if (w_des.shape(0) != 0) need(w_des.shape(0), 3, "w_des");
  if (qd_max.shape(0) != 0) need(qd_max.shape(0), n_, "qd_max");
  if (rows != 2 && rows != 3 && rows != 6)
    throw std::invalid_argument("rows must be 2, 3 or 6");
  double *pq;
  Out1 qd = out1(n_, pq);
  double sigma_min, lam2, scale;
  rmrc_tick(qpos.data(), p_des.data(), v_des.data(),
            R_des.shape(0) == 9 ? R_des.data() : nullptr,
            w_des.shape(0) == 3 ? w_des.data() : nullptr, momentum.data(), rows,
            gain_position, gain_orientation, sigma_threshold, damping_max,
            std::vector<double>(qd_max.data(), qd_max.data() + qd_max.shape(0)), pq,
            sigma_min, lam2, scale);
  return nb::make_tuple(qd, sigma_min, lam2, scale);
}

// rmrc_command on raw arrays (the C++ loop calls it per tick): qpos (nq), p_des, v_des (3),
// R_des (9, row-major) and w_des (3) or nullptr, momentum (6), qd_max (n) or empty; writes
// qd_out (n). The arguments are checked by the callers.
void Kernel::rmrc_tick(const double *qpos, const double *p_des, const double *v_des,
                       const double *R_des, const double *w_des, const double *momentum,
                       int rows, double gain_position, double gain_orientation,
                       double sigma_threshold, double damping_max,
                       const std::vector<double> &qd_max, double *pq, double &sigma_min,
                       double &lam2, double &scale) {
  const double *x = qpos;
  set_q(x, x + 3, x + FREE_NQ);
  j_star();
  const Eigen::Map<const Vec6> h(momentum);
  Vec6 drift = Vec6::Zero();
  if (!h.isZero(0)) drift.noalias() = Me_ * h;
  const Eigen::Vector3d p_ee = data_.oMf[ee_].translation();
  Vec6 u;
  const int mp = rows < 3 ? rows : 3;
  for (int i = 0; i < mp; ++i)
    u[i] = v_des[i] + gain_position * (p_des[i] - p_ee[i]) - drift[i];
  if (rows == 6) {  // orientation error log(R_des R^T) (trajectory.orientation_error)
    Eigen::Vector3d eo = Eigen::Vector3d::Zero();  // no R_des (empty): hold the current one
    if (R_des) {
      Eigen::Matrix3d Rd;
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) Rd(a, b) = R_des[3 * a + b];
      eo = pin::log3(Eigen::Matrix3d(Rd * data_.oMf[ee_].rotation().transpose()));
    }
    for (int i = 0; i < 3; ++i)
      u[3 + i] = (w_des ? w_des[i] : 0.0) + gain_orientation * eo[i] - drift[3 + i];
  }
  const auto J = Jstar_.topRows(rows);
  Eigen::Map<Eigen::VectorXd> qdv(pq, n_);
  if (rows == 3) {
    dls3(Jstar_, u.head<3>(), sigma_threshold, damping_max, pq, sigma_min, lam2);
  } else {
    // J = U S V^T  =>  J^T (J J^T + l^2 I)^-1 u = V diag(s / (s^2 + l^2)) U^T u
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(J, Eigen::ComputeThinU | Eigen::ComputeThinV);
    const Eigen::VectorXd s = svd.singularValues();
    sigma_min = s[s.size() - 1];
    lam2 = damping_sq(sigma_min, sigma_threshold, damping_max);
    const Eigen::VectorXd w =
        (s.array() / (s.array() * s.array() + lam2)).matrix().cwiseProduct(
            svd.matrixU().transpose() * u.head(rows));
    qdv.noalias() = svd.matrixV() * w;
  }
  scale = limit_rates(pq, n_, qd_max);
}

// the closed-form 3x3 algebra of DampedInverse.solve, same operation order (J3: J*'s top rows)
void Kernel::dls3(const Eigen::MatrixXd &J3, const Eigen::Vector3d &u, double sigma_threshold,
                  double damping_max, double *out, double &sigma_min, double &lam2) {
  const auto J = J3.topRows(3);
  const Eigen::Matrix3d A = J * J.transpose();
  double lo, mid, hi;
  sym3_eigs(A, lo, mid, hi);
  if (mid < TRIG_RELIABLE * hi)
    lo = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(A, Eigen::EigenvaluesOnly)
             .eigenvalues()[0];
  sigma_min = std::sqrt(std::max(lo, 0.0));
  lam2 = damping_sq(sigma_min, sigma_threshold, damping_max);
  const Eigen::Vector3d y = solve3(A, lam2, u);
  Eigen::Map<Eigen::VectorXd>(out, J.cols()).noalias() = J.transpose() * y;
}

// FreeFloatingRobot.base_frame_maps_batch at k joint configurations Q (k, n), base at the
// identity pose: (J_base_b (k, 6, n), D_b (k, 6, 6), com_b (k, 3)).
nb::tuple Kernel::base_frame_maps_batch(Mat Q) {
  need(Q.shape(1), n_, "Q columns");
  const size_t k = Q.shape(0);
  double *pJ = alloc(k * 6 * n_), *pD = alloc(k * 36), *pc = alloc(k * 3);
  Out3 Jo(pJ, {k, 6, static_cast<size_t>(n_)}, owner(pJ));
  Out3 Do(pD, {k, 6, 6}, owner(pD));
  Out2 Co(pc, {k, 3}, owner(pc));
  q_.head<FREE_NQ>() << 0, 0, 0, 0, 0, 0, 1;
  Mat6 D;
  for (size_t i = 0; i < k; ++i) {
    for (int j = 0; j < n_; ++j) q_[FREE_NQ + j] = Q.data()[i * n_ + j];
    rec_.run(q_.data(), false);  // com, I_G, A_m (kernel/jstar.hpp), as ccrba gives them
    const Eigen::Vector3d com = rec_.origin + rec_.com_rel;
    shift_rows(-com, rec_.Ig_inverse(), D);  // shift to the base origin: r = -com_b
    Eigen::Map<Eigen::Matrix<double, 6, 6, Eigen::RowMajor>>{pD + 36 * i} = D;
    rec_.base_twist_map(-com, pJ + i * 6 * n_);  // -(D A_m), row-major (6, n)
    Eigen::Map<Eigen::Vector3d>{pc + 3 * i} = com;
  }
  return nb::make_tuple(Jo, Do, Co);
}

// For the comparison of the two routes of j_star() at a Pinocchio q (nq,): (J* (6, n), Me
// (6, 6), ee pose (4, 4)) by the lean recursion, then the same by j_star_ccrba().
nb::tuple Kernel::j_star_routes(Vec q) {
  need(q.shape(0), model_.nq, "q");
  for (int i = 0; i < model_.nq; ++i) q_[i] = q.data()[i];
  nb::list out;
  for (int route = 0; route < 2; ++route) {
    if (route == 0) j_star();
    else j_star_ccrba();
    double *pm, *pT;
    Out2 Me = out2(6, 6, pm), T = out2(4, 4, pT);
    Eigen::Map<Eigen::Matrix<double, 6, 6, Eigen::RowMajor>>{pm} = Me_;
    Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>{pT} =
        data_.oMf[ee_].toHomogeneousMatrix();
    out.append(copy_jstar(6));
    out.append(Me);
    out.append(T);
  }
  return nb::tuple(out);
}

// For the equivalence test: (A_G (6, nv), com (3,)) at a Pinocchio q (nq,).
nb::tuple Kernel::centroidal(Vec q) {
  need(q.shape(0), model_.nq, "q");
  for (int i = 0; i < model_.nq; ++i) q_[i] = q.data()[i];
  pin::ccrba(model_, data_, q_, v_);
  double *pa, *pc;
  Out2 A = out2(6, model_.nv, pa);
  Out1 c = out1(3, pc);
  Eigen::Map<RowMat> A_v(pa, 6, model_.nv);
  A_v = data_.Ag;
  Eigen::Map<Eigen::Vector3d> c_v(pc);
  c_v = data_.com[0];
  return nb::make_tuple(A, c);
}

double Kernel::damping_sq(double sigma_min, double sigma_threshold, double damping_max) {
  if (sigma_min >= sigma_threshold || sigma_threshold == 0) return 0.0;
  const double r = sigma_min / sigma_threshold;
  return damping_max * damping_max * (1.0 - r * r);
}

// rmrc._sym3_eigs: the two largest by the trigonometric method, the smallest as
// det / (largest * middle).
void Kernel::sym3_eigs(const Eigen::Matrix3d &A, double &lo, double &mid, double &hi) {
  const double a = A(0, 0), b = A(0, 1), c = A(0, 2), d = A(1, 1), e = A(1, 2), f = A(2, 2);
  const double p1 = b * b + c * c + e * e;
  const double q = (a + d + f) / 3.0;
  const double p2 = (a - q) * (a - q) + (d - q) * (d - q) + (f - q) * (f - q) + 2.0 * p1;
  if (p2 <= 1e-300) {
    lo = mid = hi = q;
    return;
  }
  const double p = std::sqrt(p2 / 6.0);
  const double ba = (a - q) / p, bd = (d - q) / p, bf = (f - q) / p;
  const double bb = b / p, bc = c / p, be = e / p;
  const double r = 0.5 * (ba * (bd * bf - be * be) - bb * (bb * bf - be * bc) +
                          bc * (bb * be - bd * bc));
  const double phi = std::acos(std::min(1.0, std::max(-1.0, r))) / 3.0;
  hi = q + 2.0 * p * std::cos(phi);
  lo = q + 2.0 * p * std::cos(phi + 2.0 * M_PI / 3.0);
  mid = 3.0 * q - hi - lo;
  const double det = a * (d * f - e * e) - b * (b * f - e * c) + c * (b * e - d * c);
  if (mid > 0) lo = det / (hi * mid);
}

// rmrc._solve3: (A + lam2 I)^-1 u by the adjugate.
Eigen::Vector3d Kernel::solve3(const Eigen::Matrix3d &A, double lam2,
                               const Eigen::Vector3d &u) {
  const double a = A(0, 0) + lam2, b = A(0, 1), c = A(0, 2), d = A(1, 1) + lam2, e = A(1, 2),
               f = A(2, 2) + lam2;
  const double c00 = d * f - e * e, c01 = c * e - b * f, c02 = b * e - c * d;
  const double c11 = a * f - c * c, c12 = b * c - a * e, c22 = a * d - b * b;
  const double det = a * c00 + b * c01 + c * c02;
  const double x = u[0], y = u[1], z = u[2];
  return Eigen::Vector3d((c00 * x + c01 * y + c02 * z) / det,
                         (c01 * x + c11 * y + c12 * z) / det,
                         (c02 * x + c12 * y + c22 * z) / det);
}
