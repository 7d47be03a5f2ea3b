// kernel/bindings.hpp: the binding function of each part of the kernel, which module.cpp's
// NB_MODULE calls in turn (nanobind only: module.cpp compiles without Pinocchio).
//
//   bind_model.cpp    class Kernel (kernel_model.hpp): J*, the task terms, the RMRC tick, the
//                     batch of momentum-model maps, the comparison routes; it calls
//                     bind_analysis (bind_analysis.cpp, declared in kernel_model.hpp) for the
//                     Kernel methods of the after-loop analysis (analysis.hpp)
//   bind_state.cpp    state_from_mj (state.hpp)
//   bind_target.cpp   a free target's torque-free attitude by RK4 (controller/target_motion.py)
//   bind_loop.cpp     class Loop, the closed loop in C++ (loop.hpp; only with
//                     FREEFLOAT_WITH_MUJOCO)
//   bind_samples.cpp  mujoco_samples: MuJoCo's read-outs at the recorded states (only with
//                     FREEFLOAT_WITH_MUJOCO)

#pragma once

#include <nanobind/nanobind.h>

void bind_model(nanobind::module_ &m);
void bind_state(nanobind::module_ &m);
void bind_target(nanobind::module_ &m);
#ifdef FREEFLOAT_WITH_MUJOCO
void bind_loop(nanobind::module_ &m);
void bind_samples(nanobind::module_ &m);
#endif
