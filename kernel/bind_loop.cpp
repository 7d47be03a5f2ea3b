// kernel/bind_loop.cpp: the binding of the closed loop in C++ (class Loop, kernel/loop.hpp),
// compiled only with FREEFLOAT_WITH_MUJOCO (setup.py: the mujoco headers were found).

#ifdef FREEFLOAT_WITH_MUJOCO

#include <cstdint>
#include <string>

#include "bindings.hpp"
#include "loop.hpp"

void bind_loop(nb::module_ &m) {
  nb::class_<Loop>(m, "Loop")
      .def(nb::init<uintptr_t, uintptr_t, const std::string &, Buf1, Buf2, Buf2, Buf2, int,
                    double, double, int, Buf2, Buf2, Buf2, Buf1>())
      .def("set_rmrc", &Loop::set_rmrc, nb::keep_alive<1, 2>())
      .def("set_library", &Loop::set_library)
      .def("set_prescribed", &Loop::set_prescribed)
      .def("set_computed_torque", &Loop::set_computed_torque, nb::keep_alive<1, 2>())
      .def("set_rac_torque", &Loop::set_rac_torque, nb::keep_alive<1, 2>())
      .def("set_rac_rate", &Loop::set_rac_rate, nb::keep_alive<1, 2>())
      .def("set_rmrc_task", &Loop::set_rmrc_task, nb::keep_alive<1, 2>())
      .def("set_composite", &Loop::set_composite, nb::keep_alive<1, 2>())
      .def("set_post_capture", &Loop::set_post_capture, nb::arg("kind"), nb::arg("k").none(),
           nb::arg("momentum"), nb::arg("qd_max"), nb::arg("q_lower"), nb::arg("q_upper"),
           nb::arg("gain"), nb::arg("diag"), nb::arg("handed"), nb::arg("finish"),
           nb::keep_alive<1, 3>())
      .def("set_reference", &Loop::set_reference)
      .def("set_python", &Loop::set_python)
      .def("set_selection", &Loop::set_selection)
      .def("add_sensor", &Loop::add_sensor)
      .def("set_handed", &Loop::set_handed)
      .def("set_joints", &Loop::set_joints)
      .def("set_watch", &Loop::set_watch, nb::arg("watch").none())
      .def("clear_controller", &Loop::clear_controller)
      .def("set_delay", &Loop::set_delay)
      .def("run", &Loop::run, nb::arg("k0"), nb::arg("k1"), nb::arg("stop").none())
      .def("release", &Loop::release)
      .def_prop_ro("k", &Loop::k)
      .def_prop_ro("ticks_done", &Loop::ticks_done);
  m.attr("LOOP_MUJOCO_VERSION") = mjVERSION_HEADER;
}

#endif  // FREEFLOAT_WITH_MUJOCO
