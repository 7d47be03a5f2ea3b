// kernel/jstar.hpp: the lean O(n) recursion behind Kernel::j_star() and
// Kernel::base_frame_maps_batch(): exactly what J* = J_m - X_eeG I_G^-1 A_m
// (controller/robot.py, FreeFloatingRobot._j_star) and the prediction's momentum-model maps
// (FreeFloatingRobot.base_frame_maps_batch) need, and nothing else:
//
//   1. forward kinematics of the joints (world axes),
//   2. composite rigid-body inertias accumulated backwards (mass, first moment, second moment
//      about one point, world axes),
//   3. the arm columns A_m of the centroidal momentum map A_G (linear momentum; angular
//      momentum about the CoM),
//   4. the end-effector Jacobian columns (LOCAL_WORLD_ALIGNED: twist at the frame origin, world
//      axes) of the joints on the end-effector's support path,
//   5. the total mass, the CoM and the rotational inertia I_G about the CoM.
//
// It replaces pinocchio::ccrba + getFrameJacobian + Inertia::inverse (the route
// Kernel::j_star_ccrba() keeps for the comparison tests), which compute more than J* needs:
// the 6 free-joint columns of A_G and of data.J, a generic joint visitor per joint, spatial
// inertias moved by SE3 actions and merged by the parallel-axis rule, a 6x6 inverse and 6x6
// products. Here the joint types are the kernel's (RX/RY/RZ, unaligned revolute, PX/PY/PZ,
// unaligned prismatic, the free root; Kernel's joint_from refuses the rest), each with its own
// closed form, and every work array is a member sized once by init(): run() allocates nothing.
//
// All positions are relative to the root joint's origin (world axes): J*, A_m and I_G do not
// depend on where the system is, and measuring from the base keeps the second moment about the
// reference point small (the rounding of I_G = K - M [c]x^T [c]x grows with the distance from
// the reference point to the CoM). `origin` is the root joint's world position, added back to
// the end-effector position and the CoM.
//
// The formulas are the textbook ones (Featherstone, Rigid Body Dynamics Algorithms, ch. 6 and
// the centroidal map of Orin & Goswami), in the same frame conventions as Pinocchio's (A_G
// rows [linear; angular about the CoM], twists [linear; angular]); the two routes agree to
// rounding (tests/kernel/test_kernel_jstar.py: 1e-13 relative).

#pragma once

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "pinocchio/math.hpp"
#include "pinocchio/multibody.hpp"
#include "pinocchio/multibody/joint.hpp"
#include "pinocchio/spatial.hpp"

namespace freefloat {

class JStarRecursion {
 public:
  using Vec3 = Eigen::Vector3d;
  using Mat3 = Eigen::Matrix3d;
  // the 6 distinct entries of a symmetric 3x3 matrix: xx, xy, xz, yy, yz, zz
  using Sym3 = Eigen::Matrix<double, 6, 1, Eigen::DontAlign>;

  enum Kind : int { RX, RY, RZ, RU, PX, PY, PZ, PU };

  // Reads the joint kinds, axes, placements and inertias of `model` (root: a free joint, then
  // one-dof joints of the kernel's types) and the end-effector frame's parent joint and
  // placement. Throws std::invalid_argument on anything else.
  void init(const pinocchio::Model &model, pinocchio::FrameIndex ee) {
    const int nj = model.njoints;
    if (nj < 2 || model.joints[1].shortname() != "JointModelFreeFlyer" || model.parents[1] != 0)
      throw std::invalid_argument("the root joint is not a free joint on the universe");
    n_ = nj - 2;
    if (model.nv != 6 + n_ || model.nq != 7 + n_)
      throw std::invalid_argument("the recursion covers a free root and one-dof joints only");
    joints_.assign(nj, Joint());
    for (int j = 1; j < nj; ++j) {
      Joint &J = joints_[j];
      const auto &jm = model.joints[j];
      J.parent = static_cast<int>(model.parents[j]);
      const std::string t = jm.shortname();
      if (j >= 2) {
        if (jm.nv() != 1 || jm.nq() != 1 || jm.idx_v() != 6 + (j - 2) ||
            jm.idx_q() != 7 + (j - 2) || J.parent < 1 || J.parent >= j)
          throw std::invalid_argument("joint " + model.names[j] + " (" + t +
                                      ") is not a one-dof joint in tree order");
        if (t == "JointModelRX") J.kind = RX;
        else if (t == "JointModelRY") J.kind = RY;
        else if (t == "JointModelRZ") J.kind = RZ;
        else if (t == "JointModelPX") J.kind = PX;
        else if (t == "JointModelPY") J.kind = PY;
        else if (t == "JointModelPZ") J.kind = PZ;
        else if (t == "JointModelRevoluteUnaligned") {
          J.kind = RU;
          J.axis = boost::get<pinocchio::JointModelRevoluteUnaligned>(jm.toVariant()).axis;
        } else if (t == "JointModelPrismaticUnaligned") {
          J.kind = PU;
          J.axis = boost::get<pinocchio::JointModelPrismaticUnaligned>(jm.toVariant()).axis;
        } else {
          throw std::invalid_argument("joint type " + t + " is not covered by the recursion");
        }
      }
      const pinocchio::SE3 &P = model.jointPlacements[j];
      J.Rp = P.rotation();
      J.pp = P.translation();
      J.Rp_identity = J.Rp == Mat3::Identity();  // exact: then R_parent * Rp is R_parent
      const pinocchio::Inertia &Y = model.inertias[j];
      J.m = Y.mass();
      J.lever = Y.lever();
      J.Ic = Y.inertia().matrix();
    }
    if (model.frames[ee].parentJoint < 1)
      throw std::invalid_argument("the end-effector frame is fixed to the universe");
    ee_ = site(model, ee);
    A.resize(6, n_);
  }

  int n() const { return n_; }

  // Steps 1-5 at the Pinocchio configuration q (nq: root position, quaternion (x, y, z, w),
  // joint values). With `ee`, also the end-effector pose (R_ee, p_ee).
  void run(const double *q, bool ee) {
    // root (JointModelFreeFlyer::calc: M = SE3(quat.matrix(), position)), then its placement
    Joint &R0 = joints_[1];
    const Eigen::Map<const Vec3> t(q);
    const Mat3 Rq = Eigen::Quaterniond(q[6], q[3], q[4], q[5]).toRotationMatrix();
    origin = R0.pp + R0.Rp * t;
    R0.R = R0.Rp_identity ? Rq : (R0.Rp * Rq).eval();
    R0.p.setZero();
    body(R0);
    const int nj = n_ + 2;
    for (int j = 2; j < nj; ++j) {  // 1. forward kinematics, 2. body terms
      Joint &J = joints_[j];
      const Joint &P = joints_[J.parent];
      // G = R_parent Rp: the joint frame before the joint's own motion
      if (J.Rp_identity) J.G = P.R;
      else J.G.noalias() = P.R * J.Rp;
      J.p = P.p;
      J.p.noalias() += P.R * J.pp;
      const double x = q[7 + (j - 2)];
      switch (J.kind) {
        case RX: case RY: case RZ: {  // JointModelR{X,Y,Z}: a rotation about a frame axis
          double s, c;
          pinocchio::SINCOS(x, &s, &c);
          const int a = J.kind - RX, b = (a + 1) % 3, d = (a + 2) % 3;
          J.R.col(a) = J.G.col(a);
          J.R.col(b) = c * J.G.col(b) + s * J.G.col(d);
          J.R.col(d) = c * J.G.col(d) - s * J.G.col(b);
          J.a = J.G.col(a);
          break;
        }
        case RU: {  // JointModelRevoluteUnaligned: Rodrigues, as pinocchio::toRotationMatrix
          Mat3 Rl;
          pinocchio::toRotationMatrix(J.axis, x, Rl);
          J.R.noalias() = J.G * Rl;
          J.a.noalias() = J.G * J.axis;
          break;
        }
        default: {  // JointModelP{X,Y,Z} / PrismaticUnaligned: a translation along the axis
          J.R = J.G;
          J.a = J.kind == PU ? (J.G * J.axis).eval() : J.G.col(J.kind - PX).eval();
          J.p += x * J.a;
          break;
        }
      }
      body(J);
    }
    // 2. composite inertias backwards (children have larger indices), 3. the momentum
    // columns about the reference point (the subtree moving with the joint's unit twist):
    //   revolute, axis a through p: v = p x a, w = a;  prismatic: v = a, w = 0
    //   linear  = M v + w x h         (h = M c: first moment)
    //   angular = h x v + K w         (K: second moment about the reference point)
    for (int j = nj - 1; j >= 2; --j) {
      Joint &J = joints_[j];
      double *col = A.col(j - 2).data();
      const Vec3 &a = J.a;
      if (J.kind <= RU) {
        const Vec3 v = J.p.cross(a);
        const Vec3 lin = (J.M * J.p - J.h).cross(a);  // M (p x a) + a x h
        const Vec3 ang = J.h.cross(v) + sym_mul(J.K, a);
        for (int i = 0; i < 3; ++i) col[i] = lin[i], col[3 + i] = ang[i];
      } else {
        const Vec3 ang = J.h.cross(a);
        for (int i = 0; i < 3; ++i) col[i] = J.M * a[i], col[3 + i] = ang[i];
      }
      Joint &P = joints_[J.parent];
      P.M += J.M;
      P.h += J.h;
      P.K += J.K;
    }
    // 5. totals: CoM, I_G = K - M [c]x^T [c]x, its inverse (Symmetric3::inverse's adjugate)
    mass = R0.M;
    com_rel = R0.h / mass;
    const Vec3 &c = com_rel;
    const double cc = c.squaredNorm();
    const Sym3 &K = R0.K;
    IG << K[0] - mass * (cc - c[0] * c[0]), K[1] + mass * c[0] * c[1], K[2] + mass * c[0] * c[2],
        K[3] - mass * (cc - c[1] * c[1]), K[4] + mass * c[1] * c[2],
        K[5] - mass * (cc - c[2] * c[2]);
    IG_inv = sym_inverse(IG);
    // 3. angular rows about the CoM: L_G = L_ref + p x c (ccrba's Ag_ang += Ag_lin x com)
    for (int k = 0; k < n_; ++k) {
      double *col = A.col(k).data();
      const double l0 = col[0], l1 = col[1], l2 = col[2];
      col[3] += l1 * c[2] - l2 * c[1];
      col[4] += l2 * c[0] - l0 * c[2];
      col[5] += l0 * c[1] - l1 * c[0];
    }
    if (!ee) return;
    // 4. end-effector pose (oMf = oMi[parent] * placement)
    site_pose(ee_, R_ee, p_ee_rel);
  }

  // J* = J_m - X_eeG I_G^-1 A_m after run(q, true), column by column with the structure of
  // X_eeG I_G^-1 = [[E/M, -[r]x I_G^-1], [0, I_G^-1]], r = p_ee - c (robot._j_star):
  //   y = I_G^-1 A_ang,   J*_ang = J_ang - y,   J*_lin = J_lin - A_lin / M + r x y,
  // J_m's columns (LOCAL_WORLD_ALIGNED): revolute a x (p_ee - p), a; prismatic a, 0; zero off
  // the end-effector's support path. Jstar: 6 x n, column-major.
  void j_star(double *Jstar) const { site_jacobians(ee_, p_ee_rel, Jstar, nullptr); }

  // An end-effector frame (the robot's own, or a further hand of a tree: the several hands of
  // a multi-site task): its parent joint, placement and support path, for site_pose /
  // site_jacobians.
  struct Site {
    int parent = 0;
    Mat3 R = Mat3::Identity();
    Vec3 p = Vec3::Zero();
    std::vector<char> on_path;  // by joint index
  };
  Site site(const pinocchio::Model &model, pinocchio::FrameIndex f) const {
    Site s;
    const pinocchio::Frame &fr = model.frames[f];
    s.parent = static_cast<int>(fr.parentJoint);
    if (s.parent < 1) throw std::invalid_argument("frame " + fr.name + " is fixed to the universe");
    s.R = fr.placement.rotation();
    s.p = fr.placement.translation();
    s.on_path.assign(joints_.size(), 0);
    for (pinocchio::JointIndex j : model.supports[s.parent])
      if (j >= 2) s.on_path[j] = 1;
    return s;
  }
  // after run(): the site's rotation (world) and position - origin [m] (oMi[parent] * placement)
  void site_pose(const Site &s, Mat3 &R, Vec3 &p_rel) const {
    const Joint &E = joints_[s.parent];
    R.noalias() = E.R * s.R;
    p_rel = E.p;
    p_rel.noalias() += E.R * s.p;
  }
  // after run(): the site's J* (the column formula above, with the site's path and position)
  // and, with Jfixed, its fixed-base Jacobian J_m (LOCAL_WORLD_ALIGNED); both 6 x n
  // column-major.
  void site_jacobians(const Site &s, const Vec3 &p_rel, double *Jstar, double *Jfixed) const {
    const Vec3 r = p_rel - com_rel;
    const double minv = 1.0 / mass;
    for (int k = 0; k < n_; ++k) {
      const Joint &J = joints_[k + 2];
      const double *col = A.col(k).data();
      const Vec3 y = sym_mul(IG_inv, Vec3(col[3], col[4], col[5]));
      Vec3 jl = Vec3::Zero(), ja = Vec3::Zero();
      if (s.on_path[k + 2]) {
        if (J.kind <= RU) {
          jl = J.a.cross(p_rel - J.p);
          ja = J.a;
        } else {
          jl = J.a;
        }
      }
      const Vec3 ry = r.cross(y);
      double *o = Jstar + 6 * k;
      for (int i = 0; i < 3; ++i) {
        o[i] = jl[i] - col[i] * minv + ry[i];
        o[3 + i] = ja[i] - y[i];
      }
      if (Jfixed)
        for (int i = 0; i < 3; ++i) Jfixed[6 * k + i] = jl[i], Jfixed[6 * k + 3 + i] = ja[i];
    }
  }
  // after run(): the base-rotation rows of the base reaction map, J_bw = -I_G^-1 A_ang (3 x n,
  // column-major; FreeFloatingKinematics.J_base[3:]) and I_G^-1 v (the base angular rate a
  // momentum's angular part L_G gives: base_drift[3:])
  void base_rotation_rows(double *Jbw) const {
    for (int k = 0; k < n_; ++k) {
      const double *col = A.col(k).data();
      const Vec3 y = sym_mul(IG_inv, Vec3(col[3], col[4], col[5]));
      for (int i = 0; i < 3; ++i) Jbw[3 * k + i] = -y[i];
    }
  }
  Vec3 ig_inv_times(const Vec3 &v) const { return sym_mul(IG_inv, v); }

  // -(D A_m) with D = X_bG I_G^-1 (base_frame_maps_batch's shift to the base origin, r =
  // -com): the same column formula as j_star with J_m = 0, written row-major (6, n) at out.
  void base_twist_map(const Vec3 &r, double *out) const {
    const double minv = 1.0 / mass;
    for (int k = 0; k < n_; ++k) {
      const double *col = A.col(k).data();
      const Vec3 y = sym_mul(IG_inv, Vec3(col[3], col[4], col[5]));
      const Vec3 ry = r.cross(y);
      for (int i = 0; i < 3; ++i) {
        out[i * n_ + k] = -(col[i] * minv) + ry[i];
        out[(3 + i) * n_ + k] = -y[i];
      }
    }
  }

  // I_G^-1 as the 6x6 spatial inverse of the centroidal inertia (Inertia::inverse with a zero
  // lever: blockdiag(E / M, I_G^-1)).
  Eigen::Matrix<double, 6, 6> Ig_inverse() const {
    Eigen::Matrix<double, 6, 6> M = Eigen::Matrix<double, 6, 6>::Zero();
    M.diagonal().head<3>().setConstant(1.0 / mass);
    M.bottomRightCorner<3, 3>() = sym_full(IG_inv);
    return M;
  }

  static Mat3 sym_full(const Sym3 &S) {
    Mat3 M;
    M << S[0], S[1], S[2], S[1], S[3], S[4], S[2], S[4], S[5];
    return M;
  }

  // outputs of run()
  Eigen::Matrix<double, 6, Eigen::Dynamic> A;  // A_m: [linear; angular about the CoM], world
  double mass = 0;                             // [kg]
  Vec3 origin, com_rel;                        // root origin (world); CoM - origin [m]
  Sym3 IG, IG_inv;                             // I_G about the CoM, world axes [kg m^2], inverse
  Mat3 R_ee;                                   // end-effector rotation (world)
  Vec3 p_ee_rel;                               // end-effector position - origin [m]

 private:
  struct Joint {
    int kind = RX, parent = 0;
    bool Rp_identity = false;
    Mat3 Rp = Mat3::Identity(), Ic = Mat3::Zero();  // placement rotation; inertia at the CoM
    Vec3 pp = Vec3::Zero(), axis = Vec3::Zero(), lever = Vec3::Zero();
    double m = 0;
    // work: G = R_parent Rp, world rotation, origin (relative), world axis; composite inertia
    Mat3 G, R;
    Vec3 p, a, h;
    double M = 0;
    Sym3 K;
  };

  // the body's own terms in world axes: mass, first moment h = m c, second moment about the
  // reference point K = R Ic R^T + m [c]x^T [c]x (Inertia::se3Action then the parallel axes)
  static void body(Joint &J) {
    const Vec3 c = J.p + J.R * J.lever;
    const Mat3 T = J.R * J.Ic;
    const double m = J.m, cc = c.squaredNorm();
    J.M = m;
    J.h = m * c;
    J.K[0] = T.row(0).dot(J.R.row(0)) + m * (cc - c[0] * c[0]);
    J.K[1] = T.row(0).dot(J.R.row(1)) - m * c[0] * c[1];
    J.K[2] = T.row(0).dot(J.R.row(2)) - m * c[0] * c[2];
    J.K[3] = T.row(1).dot(J.R.row(1)) + m * (cc - c[1] * c[1]);
    J.K[4] = T.row(1).dot(J.R.row(2)) - m * c[1] * c[2];
    J.K[5] = T.row(2).dot(J.R.row(2)) + m * (cc - c[2] * c[2]);
  }

  static Vec3 sym_mul(const Sym3 &S, const Vec3 &v) {
    return Vec3(S[0] * v[0] + S[1] * v[1] + S[2] * v[2], S[1] * v[0] + S[3] * v[1] + S[4] * v[2],
                S[2] * v[0] + S[4] * v[1] + S[5] * v[2]);
  }

  // Symmetric3::inverse: the adjugate over the determinant
  static Sym3 sym_inverse(const Sym3 &S) {
    const double a11 = S[0], a21 = S[1], a31 = S[2], a22 = S[3], a32 = S[4], a33 = S[5];
    Sym3 r;
    r[0] = a33 * a22 - a32 * a32;
    r[1] = -(a33 * a21 - a32 * a31);
    r[2] = a32 * a21 - a22 * a31;
    r[3] = a33 * a11 - a31 * a31;
    r[4] = -(a32 * a11 - a21 * a31);
    r[5] = a22 * a11 - a21 * a21;
    const double det = a11 * r[0] + a21 * r[1] + a31 * r[2];
    return r / det;
  }

  int n_ = 0;
  std::vector<Joint> joints_;  // by Pinocchio joint index (0: the universe, unused)
  Site ee_;  // the end-effector frame
};

}  // namespace freefloat
