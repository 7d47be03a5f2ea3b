// freefloat's compiled kernel (freefloat.controller._kernel): the module, one binding function
// per part (kernel/bindings.hpp says which file binds what).
//
// The pinocchio::Model is built from what the Python side already parsed from the one MJCF
// file (kernel_model.cpp); Pinocchio is used header-only (no
// PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION), so the extension links no libpinocchio and needs
// no rpath. Every formula mirrors one Python routine, named at each function
// (controller/robot.py, controller/rmrc.py, controller/conventions.py, validation/); the Python
// routines stay the reference and the fallback.
//
// Only kernel_model.cpp, bind_model.cpp, bind_analysis.cpp and bind_loop.cpp include Pinocchio
// (through kernel_model.hpp); setup.py compiles the units in parallel.

#include <nanobind/nanobind.h>

#include "bindings.hpp"

namespace nb = nanobind;

NB_MODULE(_kernel, m) {
  m.doc() = "freefloat's compiled kernel (Pinocchio header-only): J*, the RMRC tick, the "
            "batch of momentum-model maps";
  bind_model(m);  // class Kernel, with the analysis methods (bind_analysis)
  bind_state(m);  // state_from_mj
  bind_target(m);  // torque_free_steps, torque_free_predict
#ifdef FREEFLOAT_WITH_MUJOCO
  bind_loop(m);  // class Loop
  bind_samples(m);  // mujoco_samples
#endif
}
