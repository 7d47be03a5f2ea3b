/*
 * resolved_rate.c: resolved motion rate control of the hand of a free-floating robot with the
 * generalized Jacobian J* (Umetani & Yoshida 1989), in C with nothing but libc and
 * freefloat_controller.h. The J* is this file's own (from the mass properties the harness hands
 * over in ff_description), not freefloat's: the harness judges it against MuJoCo like any
 * controller. Its Python twin is the built-in gjm_rmrc (controller/rmrc.py), position task.
 *
 * Per tick, with the base twist x_b = [v_b; w_b] (world, at the base origin) and joint rates qd:
 *   momentum  h = H_b x_b + H_bm qd            (linear; about the system CoM, world)
 *   base      x_b = H_b^-1 (h - H_bm qd)       (h constant: no external force)
 *   hand      v_e = J_b x_b + J_m qd = J* qd + J_b H_b^-1 h,  J* = J_m - J_b H_b^-1 H_bm
 *   command   qd = J*^T (J* J*^T + lambda^2 I)^-1 (v_ref + K (p_ref - p_e) - J_b H_b^-1 h),
 * lambda^2 from the smallest singular value as controller/rmrc.py DampedInverse does, then one
 * scale <= 1 on qd for the joint-rate limits.
 *
 * Parameters ([controller.params]): gain_position [1/s] (2.0), sigma_threshold [m/rad] (0.05),
 * damping_max [m/rad] (0.05). Diagnostics: sigma_min, damping_sq, scale.
 *
 * Build:  cc -std=c99 -O2 -shared -fPIC -I"$(freefloat include-dir)" resolved_rate.c \
 *            -o libresolved_rate.so -lm
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "freefloat_controller.h"

static const double PI = 3.14159265358979323846;

typedef struct {
  const ff_description *d;
  double gain, sigma_threshold, damping_max;
  /* per body, world: rotation, origin, CoM, joint axis */
  double *R, *p, *c, *z;
  double *H; /* (6, 6 + n) momentum map, column-major by generalized velocity */
  double *Jstar; /* (3, n) */
} rr_state;

static void matmul3(const double *A, const double *B, double *C) { /* C = A B (3x3) */
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      C[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
}

static void matvec3(const double *A, const double *x, double *y) {
  for (int i = 0; i < 3; ++i) y[i] = A[3 * i] * x[0] + A[3 * i + 1] * x[1] + A[3 * i + 2] * x[2];
}

static void cross(const double *a, const double *b, double *out) {
  out[0] = a[1] * b[2] - a[2] * b[1];
  out[1] = a[2] * b[0] - a[0] * b[2];
  out[2] = a[0] * b[1] - a[1] * b[0];
}

/* Rotation by angle about a unit axis (Rodrigues), row-major. */
static void axis_angle(const double *u, double a, double *R) {
  const double c = cos(a), s = sin(a), t = 1 - c;
  const double x = u[0], y = u[1], z = u[2];
  R[0] = t * x * x + c;     R[1] = t * x * y - s * z; R[2] = t * x * z + s * y;
  R[3] = t * x * y + s * z; R[4] = t * y * y + c;     R[5] = t * y * z - s * x;
  R[6] = t * x * z - s * y; R[7] = t * y * z + s * x; R[8] = t * z * z + c;
}

/* Forward kinematics: every body's world rotation, origin, CoM and joint axis. */
static void kinematics(rr_state *s, const ff_input *in) {
  const ff_description *d = s->d;
  const double *qw = in->quat_world_base;
  const double w = qw[0], x = qw[1], y = qw[2], z = qw[3];
  double *R0 = s->R;
  R0[0] = 1 - 2 * (y * y + z * z); R0[1] = 2 * (x * y - w * z);     R0[2] = 2 * (x * z + w * y);
  R0[3] = 2 * (x * y + w * z);     R0[4] = 1 - 2 * (x * x + z * z); R0[5] = 2 * (y * z - w * x);
  R0[6] = 2 * (x * z - w * y);     R0[7] = 2 * (y * z + w * x);     R0[8] = 1 - 2 * (x * x + y * y);
  memcpy(s->p, in->p_world_base, 3 * sizeof(double));
  memset(s->z, 0, 3 * sizeof(double));
  for (int k = 0; k < d->n_bodies; ++k) {
    double *Rk = s->R + 9 * k, *pk = s->p + 3 * k, *zk = s->z + 3 * k;
    if (k > 0) {
      const int par = d->parent[k];
      const double *Rp = s->R + 9 * par, *pp = s->p + 3 * par;
      const double *ax = d->joint_axis + 3 * k;
      const double qk = in->q[d->joint_index[k]];
      double Rpk[9], off[3];
      matmul3(Rp, d->body_rotation + 9 * k, Rpk); /* world-from-body at q = 0 */
      matvec3(Rp, d->body_position + 3 * k, off);
      for (int i = 0; i < 3; ++i) pk[i] = pp[i] + off[i];
      matvec3(Rpk, ax, zk); /* the axis is fixed in the body's frame */
      if (d->joint_type[k] == FF_JOINT_REVOLUTE) {
        double Rj[9];
        axis_angle(ax, qk, Rj);
        matmul3(Rpk, Rj, Rk);
      } else {
        memcpy(Rk, Rpk, sizeof Rpk);
        for (int i = 0; i < 3; ++i) pk[i] += zk[i] * qk;
      }
    }
    double cl[3];
    matvec3(Rk, d->body_com + 3 * k, cl);
    for (int i = 0; i < 3; ++i) s->c[3 * k + i] = pk[i] + cl[i];
  }
}

/* Whether joint j (body b_j) moves body k: b_j is k or one of its ancestors. */
static int moves(const ff_description *d, int bj, int k) {
  for (; k >= 0; k = d->parent[k])
    if (k == bj) return 1;
  return 0;
}

/* Velocity of point r (world) on body k and that body's angular velocity, for the unit
 * generalized velocity `col` (0..5: base v, w; 6 + j: joint j). */
static void unit_motion(const rr_state *s, int col, int k, const double *r, double *v,
                        double *w) {
  const ff_description *d = s->d;
  memset(v, 0, 3 * sizeof(double));
  memset(w, 0, 3 * sizeof(double));
  if (col < 3) {
    v[col] = 1;
    return;
  }
  if (col < 6) { /* base rotation about world axis col - 3, through the base origin */
    double e[3] = {0, 0, 0}, rr[3];
    e[col - 3] = 1;
    for (int i = 0; i < 3; ++i) rr[i] = r[i] - s->p[i];
    cross(e, rr, v);
    memcpy(w, e, sizeof e);
    return;
  }
  const int j = col - 6;
  int bj = -1;
  for (int b = 1; b < d->n_bodies; ++b)
    if (d->joint_index[b] == j) bj = b;
  if (bj < 0 || !moves(d, bj, k)) return;
  const double *z = s->z + 3 * bj, *o = s->p + 3 * bj;
  if (d->joint_type[bj] == FF_JOINT_REVOLUTE) {
    double rr[3];
    for (int i = 0; i < 3; ++i) rr[i] = r[i] - o[i];
    cross(z, rr, v);
    memcpy(w, z, 3 * sizeof(double));
  } else {
    memcpy(v, z, 3 * sizeof(double));
  }
}

/* H (6 x (6 + n)): momentum [p; L about the system CoM] per unit generalized velocity. */
static void momentum_map(rr_state *s) {
  const ff_description *d = s->d;
  const int nc = 6 + d->n_joints;
  double G[3] = {0, 0, 0}, M = 0;
  for (int k = 0; k < d->n_bodies; ++k) {
    M += d->body_mass[k];
    for (int i = 0; i < 3; ++i) G[i] += d->body_mass[k] * s->c[3 * k + i];
  }
  for (int i = 0; i < 3; ++i) G[i] /= M;
  for (int col = 0; col < nc; ++col) {
    double *h = s->H + 6 * col;
    memset(h, 0, 6 * sizeof(double));
    for (int k = 0; k < d->n_bodies; ++k) {
      const double m = d->body_mass[k], *ck = s->c + 3 * k, *Rk = s->R + 9 * k;
      double v[3], w[3], Iw[3], tmp[3], rg[3], mv[3], rxmv[3];
      unit_motion(s, col, k, ck, v, w);
      /* I_world w = R I_body R^T w */
      const double wb[3] = {Rk[0] * w[0] + Rk[3] * w[1] + Rk[6] * w[2],
                            Rk[1] * w[0] + Rk[4] * w[1] + Rk[7] * w[2],
                            Rk[2] * w[0] + Rk[5] * w[1] + Rk[8] * w[2]};
      matvec3(d->body_inertia + 9 * k, wb, tmp);
      matvec3(Rk, tmp, Iw);
      for (int i = 0; i < 3; ++i) rg[i] = ck[i] - G[i], mv[i] = m * v[i];
      cross(rg, mv, rxmv);
      for (int i = 0; i < 3; ++i) h[i] += mv[i], h[3 + i] += Iw[i] + rxmv[i];
    }
  }
}

/* Solves A x = b in place (A n x n row-major, partial pivoting); 0: singular. */
static int solve(double *A, double *b, int n, int nrhs) {
  for (int c = 0; c < n; ++c) {
    int piv = c;
    for (int r = c + 1; r < n; ++r)
      if (fabs(A[n * r + c]) > fabs(A[n * piv + c])) piv = r;
    if (A[n * piv + c] == 0) return 0;
    if (piv != c) {
      for (int j = 0; j < n; ++j) {
        double t = A[n * c + j]; A[n * c + j] = A[n * piv + j]; A[n * piv + j] = t;
      }
      for (int j = 0; j < nrhs; ++j) {
        double t = b[nrhs * c + j]; b[nrhs * c + j] = b[nrhs * piv + j]; b[nrhs * piv + j] = t;
      }
    }
    for (int r = c + 1; r < n; ++r) {
      const double f = A[n * r + c] / A[n * c + c];
      for (int j = c; j < n; ++j) A[n * r + j] -= f * A[n * c + j];
      for (int j = 0; j < nrhs; ++j) b[nrhs * r + j] -= f * b[nrhs * c + j];
    }
  }
  for (int r = n - 1; r >= 0; --r)
    for (int j = 0; j < nrhs; ++j) {
      double acc = b[nrhs * r + j];
      for (int k = r + 1; k < n; ++k) acc -= A[n * r + k] * b[nrhs * k + j];
      b[nrhs * r + j] = acc / A[n * r + r];
    }
  return 1;
}

/* Smallest eigenvalue of a symmetric 3x3 matrix (trigonometric closed form). */
static double sym3_min_eig(const double *A) {
  const double p1 = A[1] * A[1] + A[2] * A[2] + A[5] * A[5];
  const double q = (A[0] + A[4] + A[8]) / 3;
  if (p1 == 0) return fmin(A[0], fmin(A[4], A[8]));
  const double p2 = (A[0] - q) * (A[0] - q) + (A[4] - q) * (A[4] - q) + (A[8] - q) * (A[8] - q) +
                    2 * p1;
  const double p = sqrt(p2 / 6);
  double B[9];
  for (int i = 0; i < 9; ++i) B[i] = (A[i] - (i % 4 == 0 ? q : 0)) / p;
  const double r = 0.5 * (B[0] * (B[4] * B[8] - B[5] * B[7]) - B[1] * (B[3] * B[8] - B[5] * B[6]) +
                          B[2] * (B[3] * B[7] - B[4] * B[6]));
  const double phi = r <= -1 ? PI / 3 : r >= 1 ? 0 : acos(r) / 3;
  return q + 2 * p * cos(phi + 2 * PI / 3);
}

uint32_t freefloat_controller_abi_version(void) { return FREEFLOAT_CONTROLLER_ABI_VERSION; }

int32_t freefloat_controller_init(const ff_description *d, void **instance,
                                  ff_diagnostic_names *diag, char *message, size_t size) {
  if (d->ee_body < 0 || d->ee_body >= d->n_bodies) {
    snprintf(message, size, "ee_body %d is not a body (0..%d)", d->ee_body, d->n_bodies - 1);
    return 1;
  }
  rr_state *s = calloc(1, sizeof *s);
  if (!s) return 2;
  s->d = d;
  s->gain = ff_param(d, "gain_position", 2.0);
  s->sigma_threshold = ff_param(d, "sigma_threshold", 0.05);
  s->damping_max = ff_param(d, "damping_max", 0.05);
  if (s->gain < 0 || s->sigma_threshold < 0 || s->damping_max < 0) {
    snprintf(message, size, "gain_position, sigma_threshold, damping_max must be >= 0");
    free(s);
    return 3;
  }
  const int nb = d->n_bodies, n = d->n_joints;
  s->R = calloc(9 * nb, sizeof(double));
  s->p = calloc(3 * nb, sizeof(double));
  s->c = calloc(3 * nb, sizeof(double));
  s->z = calloc(3 * nb, sizeof(double));
  s->H = calloc(6 * (6 + n), sizeof(double));
  s->Jstar = calloc(3 * n, sizeof(double));
  diag->count = 3;
  strcpy(diag->names[0], "sigma_min");
  strcpy(diag->names[1], "damping_sq");
  strcpy(diag->names[2], "scale");
  *instance = s;
  return FF_OK;
}

int32_t freefloat_controller_step(void *instance, const ff_input *in, ff_output *out) {
  rr_state *s = instance;
  const ff_description *d = s->d;
  const int n = d->n_joints;
  if (!in->has_hand) {
    snprintf(out->message, FF_MESSAGE_SIZE, "no hand reference: give the scenario a [trajectory]");
    return 4;
  }
  kinematics(s, in);
  momentum_map(s);
  /* the hand: p_e, and r = p_e - p_base */
  double pe[3], off[3], r[3];
  matvec3(s->R + 9 * d->ee_body, d->ee_position, off);
  for (int i = 0; i < 3; ++i) pe[i] = s->p[3 * d->ee_body + i] + off[i], r[i] = pe[i] - s->p[i];
  /* X = H_b^-1 [H_bm | h]: (6, n + 1) */
  double Hb[36], *X = malloc(sizeof(double) * 6 * (n + 1));
  for (int i = 0; i < 6; ++i) {
    for (int j = 0; j < 6; ++j) Hb[6 * i + j] = s->H[6 * j + i];
    for (int j = 0; j < n; ++j) X[(n + 1) * i + j] = s->H[6 * (6 + j) + i];
    X[(n + 1) * i + n] = d->momentum[i];
  }
  if (!solve(Hb, X, 6, n + 1)) {
    free(X);
    snprintf(out->message, FF_MESSAGE_SIZE, "the base inertia H_b is singular");
    return 5;
  }
  /* J_b x = v + w x r = v - r x w ; J* = J_m - J_b X[:, :n], drift = J_b X[:, n] */
  double drift[3];
  for (int j = 0; j <= n; ++j) {
    double v[3], w[3], jm[3] = {0, 0, 0}, rxw[3];
    for (int i = 0; i < 3; ++i) v[i] = X[(n + 1) * i + j], w[i] = X[(n + 1) * (3 + i) + j];
    cross(r, w, rxw);
    if (j < n) {
      double wj[3];
      unit_motion(s, 6 + j, d->ee_body, pe, jm, wj);
      for (int i = 0; i < 3; ++i) s->Jstar[n * i + j] = jm[i] - (v[i] - rxw[i]);
    } else {
      for (int i = 0; i < 3; ++i) drift[i] = v[i] - rxw[i];
    }
  }
  free(X);
  double u[3];
  for (int i = 0; i < 3; ++i)
    u[i] = in->hand_velocity[i] + s->gain * (in->hand_position[i] - pe[i]) - drift[i];
  /* DLS: J^T (J J^T + lambda^2 I)^-1 u */
  double A[9];
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k) {
      double acc = 0;
      for (int j = 0; j < n; ++j) acc += s->Jstar[n * i + j] * s->Jstar[n * k + j];
      A[3 * i + k] = acc;
    }
  const double lo = sym3_min_eig(A);
  const double sigma = sqrt(lo > 0 ? lo : 0);
  double lam2 = 0;
  if (s->sigma_threshold > 0 && sigma < s->sigma_threshold)
    lam2 = s->damping_max * s->damping_max *
           (1 - (sigma / s->sigma_threshold) * (sigma / s->sigma_threshold));
  for (int i = 0; i < 3; ++i) A[4 * i] += lam2;
  if (!solve(A, u, 3, 1)) {
    snprintf(out->message, FF_MESSAGE_SIZE, "J* J*^T is singular (sigma_min %g)", sigma);
    return 6;
  }
  double ratio = 0; /* the largest |qd_j| / qd_max_j: above 1, qd is scaled down by it */
  for (int j = 0; j < n; ++j) {
    double x = 0;
    for (int i = 0; i < 3; ++i) x += s->Jstar[n * i + j] * u[i];
    out->command[j] = x;
    ratio = fmax(ratio, fabs(x) / d->qd_max[j]);
  }
  double scale = 1;
  if (ratio > 1) {
    for (int j = 0; j < n; ++j) out->command[j] /= ratio;
    scale = 1 / ratio;
  }
  out->kind = FF_COMMAND_RATES;
  out->diagnostics[0] = sigma;
  out->diagnostics[1] = lam2;
  out->diagnostics[2] = scale;
  return FF_OK;
}

void freefloat_controller_terminate(void *instance) {
  rr_state *s = instance;
  if (!s) return;
  free(s->R), free(s->p), free(s->c), free(s->z), free(s->H), free(s->Jstar);
  free(s);
}
