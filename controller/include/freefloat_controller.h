/*
 * freefloat_controller.h: the C ABI of a controller that freefloat validates (the flight code
 * itself, compiled into a shared library), version FREEFLOAT_CONTROLLER_ABI_VERSION.
 *
 * A scenario names the library:
 *
 *     [controller]
 *     type = "shared_library"
 *     library = "build/libmy_controller.so"   # relative to the scenario file's folder
 *     [controller.params]                     # handed over as typed values and as JSON
 *     gain = 2.0
 *
 * The library exports four functions with C linkage (the init / step / terminate shape of
 * generated flight code: Simulink Embedded Coder's initialize/step/terminate, cFS and F Prime
 * components):
 *
 *     uint32_t freefloat_controller_abi_version(void);      returns FREEFLOAT_CONTROLLER_ABI_VERSION
 *     int32_t  freefloat_controller_init(const ff_description *robot, void **instance,
 *                                        ff_diagnostic_names *diagnostics,
 *                                        char *message, size_t message_size);
 *     int32_t  freefloat_controller_step(void *instance, const ff_input *in, ff_output *out);
 *     void     freefloat_controller_terminate(void *instance);
 *
 * init is called once before the first tick with the robot description (valid until terminate);
 * it allocates its state in *instance, may name up to FF_MAX_DIAGNOSTICS diagnostics, and returns
 * FF_OK or a non-zero status with a message. step is called once per control tick (every
 * ff_description.control_period seconds) with the measured state and the reference; it writes n
 * joint rates [rad/s] (out->kind = FF_COMMAND_RATES, for the velocity servos) or n joint torques
 * [N m] (FF_COMMAND_TORQUES, for the motors) into out->command (the kind of the first command
 * picks the actuator set for the whole run), the named diagnostics into out->diagnostics, and
 * returns FF_OK; any other status ends the run as a controller error at that tick, with
 * out->message. terminate is called once at the end (also after an error).
 *
 * Every pointer in ff_description and ff_input is owned by the harness; the library must not
 * free or keep pointers into ff_input beyond the call (ff_description's stay valid until
 * terminate). The harness calls one instance from one thread.
 *
 * Conventions (freefloat.controller.conventions, the same as the Python RobotState):
 *   - world frame: inertial; base attitude quaternion scalar-first (w, x, y, z), rotating base
 *     coordinates into world coordinates;
 *   - v_world_base: velocity of the base frame's origin, world axes [m/s];
 *     w_world_base: base angular velocity, world axes [rad/s];
 *   - rotation matrices are row-major, 9 doubles, R[3 * row + col];
 *   - joint order: the model's (ff_description.joint_names), the order of q, qd and commands.
 *
 * The ABI version changes when any struct layout or function signature changes; a library
 * built against another version is refused before the first tick (the harness reads
 * freefloat_controller_abi_version()). Fields are only ever appended within a version's
 * structs' struct_size.
 */
#ifndef FREEFLOAT_CONTROLLER_H
#define FREEFLOAT_CONTROLLER_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

#ifdef __cplusplus
extern "C" {
#endif

#define FREEFLOAT_CONTROLLER_ABI_VERSION 1u

#define FF_OK 0                /* step/init succeeded; any other value is an error status */
#define FF_COMMAND_RATES 0     /* out->command holds joint rates [rad/s] (velocity servos) */
#define FF_COMMAND_TORQUES 1   /* out->command holds joint torques [N m] (motors) */
#define FF_JOINT_REVOLUTE 0    /* a hinge: rotation [rad] about joint_axis */
#define FF_JOINT_PRISMATIC 1   /* a slide: translation [m] along joint_axis */
#define FF_MAX_DIAGNOSTICS 16  /* named diagnostics per controller */
#define FF_NAME_SIZE 32        /* bytes of a diagnostic's name, NUL included */
#define FF_MESSAGE_SIZE 256    /* bytes of an error message, NUL included */

/* The robot as the controller is told it (the analytic model of the same model file, or of
 * the controller's own assumed masses in a mismatch study). A kinematic tree of n_bodies
 * rigid bodies: body 0 is the free-floating base (its frame is the base pose of ff_input),
 * body k >= 1 hangs from body parent[k] through one joint (a welded body is merged into its
 * parent, its mass included). At q = 0 body k's frame is (body_position[k], body_rotation[k])
 * in its parent's frame; the joint then moves it about/along joint_axis[k] (body k's frame,
 * unit vector). */
typedef struct ff_description {
  uint32_t abi_version;           /* FREEFLOAT_CONTROLLER_ABI_VERSION of the harness */
  uint32_t struct_size;           /* sizeof(ff_description) of the harness */
  int32_t n_joints;               /* n: length of q, qd, command */
  const char *const *joint_names; /* (n) the model's joint names */
  const double *q_lower;          /* (n) position limits [rad or m]; -INFINITY: unlimited */
  const double *q_upper;          /* (n) [rad or m]; +INFINITY: unlimited */
  const double *qd_max;           /* (n) joint-rate limits the scenario sets [rad/s]; +INFINITY */
  const double *tau_max;          /* (n) torque limits of the motors [N m]; +INFINITY */
  double control_period;          /* time between two step calls [s] */
  double momentum[6];             /* system momentum at t = 0: [p [kg m/s]; L about the
                                     system CoM [N m s]], world; constant (no external force) */
  /* mass properties and kinematic tree */
  int32_t n_bodies;               /* 1 + n */
  const int32_t *parent;          /* (n_bodies) parent body, -1 for the base */
  const int32_t *joint_type;      /* (n_bodies) FF_JOINT_*; body 0: -1 (free) */
  const int32_t *joint_index;     /* (n_bodies) index into q of the body's joint; body 0: -1 */
  const double *joint_axis;       /* (n_bodies, 3) in the body's frame; body 0: zeros */
  const double *body_position;    /* (n_bodies, 3) origin in the parent's frame at q = 0 [m] */
  const double *body_rotation;    /* (n_bodies, 9) parent-from-body rotation at q = 0 */
  const double *body_mass;        /* (n_bodies) [kg] */
  const double *body_com;         /* (n_bodies, 3) centre of mass in the body's frame [m] */
  const double *body_inertia;     /* (n_bodies, 9) inertia about the CoM, body axes [kg m^2] */
  /* the end effector (the scenario's ee_site) */
  const char *ee_frame;           /* its name */
  int32_t ee_body;                /* the body it is fixed to */
  double ee_position[3];          /* in that body's frame [m] */
  double ee_rotation[9];          /* body-from-ee rotation */
  /* [controller.params] */
  const char *params_json;        /* the whole table as JSON (always valid, "{}" if empty) */
  int32_t n_params;               /* the scalar numeric (and boolean: 0/1) entries */
  const char *const *param_names; /* (n_params) */
  const double *param_values;     /* (n_params) */
} ff_description;

/* One tick: the measured state (what the flight computer is handed: with [sensors] in the
 * scenario, the sensed one) and the reference at time t. */
typedef struct ff_input {
  uint32_t struct_size;           /* sizeof(ff_input) of the harness */
  int32_t tick;                   /* 0, 1, 2, ...: the control tick */
  double t;                       /* time since the start of the run [s] */
  double p_world_base[3];         /* [m] */
  double quat_world_base[4];      /* (w, x, y, z) */
  double v_world_base[3];         /* [m/s], world axes, at the base frame's origin */
  double w_world_base[3];         /* [rad/s], world axes */
  const double *q;                /* (n) [rad or m] */
  const double *qd;               /* (n) [rad/s or m/s] */
  /* the hand reference at t (the scenario's [trajectory]); has_hand = 0: none */
  int32_t has_hand;
  double hand_position[3];        /* p_world_ee wanted [m] */
  double hand_velocity[3];        /* [m/s] */
  double hand_acceleration[3];    /* [m/s^2] */
  int32_t has_orientation;        /* pose task: the hand attitude wanted */
  double hand_rotation[9];        /* R_world_ee wanted, row-major */
  double hand_angular_velocity[3];/* [rad/s], world */
  /* the joint reference at t (the scenario's [prescribed]); has_joints = 0: none */
  int32_t has_joints;
  const double *q_ref;            /* (n) [rad] */
  const double *qd_ref;           /* (n) [rad/s] */
  const double *qdd_ref;          /* (n) [rad/s^2] */
} ff_input;

/* What step writes (the buffers are the harness's, sized n and n_diagnostics). */
typedef struct ff_output {
  int32_t kind;                   /* FF_COMMAND_RATES or FF_COMMAND_TORQUES (preset: RATES) */
  double *command;                /* (n) joint rates [rad/s] or torques [N m] */
  double *diagnostics;            /* (n_diagnostics named at init) */
  char message[FF_MESSAGE_SIZE];  /* why, when step returns a non-zero status */
} ff_output;

/* The diagnostics the controller names at init (recorded as columns ctl_<name>). */
typedef struct ff_diagnostic_names {
  int32_t count;                                  /* 0..FF_MAX_DIAGNOSTICS */
  char names[FF_MAX_DIAGNOSTICS][FF_NAME_SIZE];   /* [a-zA-Z0-9_], NUL-terminated */
} ff_diagnostic_names;

typedef uint32_t (*ff_abi_version_fn)(void);
typedef int32_t (*ff_init_fn)(const ff_description *, void **, ff_diagnostic_names *, char *,
                              size_t);
typedef int32_t (*ff_step_fn)(void *, const ff_input *, ff_output *);
typedef void (*ff_terminate_fn)(void *);

/* A scalar parameter by name ([controller.params]), or `fallback` when it is not given. */
static inline double ff_param(const ff_description *d, const char *name, double fallback) {
  for (int32_t i = 0; i < d->n_params; ++i)
    if (strcmp(d->param_names[i], name) == 0) return d->param_values[i];
  return fallback;
}

/* Whether [controller.params] gives a scalar parameter `name`. */
static inline int ff_has_param(const ff_description *d, const char *name) {
  for (int32_t i = 0; i < d->n_params; ++i)
    if (strcmp(d->param_names[i], name) == 0) return 1;
  return 0;
}

#ifdef __cplusplus
}
#endif

#endif /* FREEFLOAT_CONTROLLER_H */
