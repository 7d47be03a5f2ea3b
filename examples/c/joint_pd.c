/*
 * joint_pd.c: a joint-space PD on the scenario's prescribed joint path ([prescribed]), with no
 * J* and no model: the smallest flight controller, in C with nothing but libc and
 * freefloat_controller.h.
 *
 *   mode 0 (rates):   qd  = qd_ref + kp (q_ref - q)                 [rad/s]  (velocity servos)
 *   mode 1 (torques): tau = kp (q_ref - q) + kd (qd_ref - qd)        [N m]    (motors)
 *
 * Its Python twins: the built-in `prescribed` controller (rates, joint_gain = kp) and
 * examples/joint_pd.py (torques).
 *
 * Parameters ([controller.params]): mode (0 or 1; 0), kp ([1/s] in rates, [N m/rad] in torques;
 * 5.0), kd ([N m s/rad]; 0.0). Diagnostics: error_max (the largest |q_ref - q| [rad]).
 *
 * Build:  cc -std=c99 -O2 -shared -fPIC -I"$(freefloat include-dir)" joint_pd.c \
 *            -o libjoint_pd.so -lm
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "freefloat_controller.h"

typedef struct {
  int n, torques;
  double kp, kd;
} pd_state;

uint32_t freefloat_controller_abi_version(void) { return FREEFLOAT_CONTROLLER_ABI_VERSION; }

int32_t freefloat_controller_init(const ff_description *d, void **instance,
                                  ff_diagnostic_names *diag, char *message, size_t size) {
  const double mode = ff_param(d, "mode", 0);
  if (mode != 0 && mode != 1) {
    snprintf(message, size, "mode must be 0 (joint rates) or 1 (joint torques), got %g", mode);
    return 1;
  }
  pd_state *s = malloc(sizeof *s);
  if (!s) return 2;
  s->n = d->n_joints;
  s->torques = mode == 1;
  s->kp = ff_param(d, "kp", 5.0);
  s->kd = ff_param(d, "kd", 0.0);
  diag->count = 1;
  strcpy(diag->names[0], "error_max");
  *instance = s;
  return FF_OK;
}

int32_t freefloat_controller_step(void *instance, const ff_input *in, ff_output *out) {
  const pd_state *s = instance;
  if (!in->has_joints) {
    snprintf(out->message, FF_MESSAGE_SIZE,
             "no joint reference: give the scenario a [prescribed] table");
    return 3;
  }
  double emax = 0;
  for (int j = 0; j < s->n; ++j) {
    const double e = in->q_ref[j] - in->q[j];
    emax = fmax(emax, fabs(e));
    out->command[j] = s->torques ? s->kp * e + s->kd * (in->qd_ref[j] - in->qd[j])
                                 : in->qd_ref[j] + s->kp * e;
  }
  out->kind = s->torques ? FF_COMMAND_TORQUES : FF_COMMAND_RATES;
  out->diagnostics[0] = emax;
  return FF_OK;
}

void freefloat_controller_terminate(void *instance) { free(instance); }
