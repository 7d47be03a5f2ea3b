// kernel/bind_model.cpp: the binding of class Kernel (kernel_model.hpp, kernel_model.cpp): the
// constructor from the parsed model, J* (generalized_jacobian), the task terms, the RMRC tick,
// the batch of momentum-model maps, the comparison routes; then the analysis methods
// (bind_analysis.cpp).

#include <string>
#include <vector>

#include "bindings.hpp"
#include "kernel_model.hpp"

void bind_model(nb::module_ &m) {
  nb::class_<Kernel> k(m, "Kernel");
  k.def(nb::init<const std::vector<std::string> &, const std::vector<int> &, Mat, Mat, Vec, Mat,
                 Mat, const std::vector<std::string> &, const std::vector<std::string> &,
                 const std::vector<int> &, Mat, const std::string &>())
      .def_prop_ro("n", &Kernel::n)
      .def_prop_ro("nq", &Kernel::nq)
      .def_prop_ro("njoints", &Kernel::njoints)
      .def("generalized_jacobian", &Kernel::generalized_jacobian)
      .def("task_terms", &Kernel::task_terms)
      .def("rmrc_command", &Kernel::rmrc_command)
      .def("base_frame_maps_batch", &Kernel::base_frame_maps_batch)
      .def("centroidal", &Kernel::centroidal)
      .def("j_star_routes", &Kernel::j_star_routes)
      .def("frame_id", &Kernel::frame_id);
  bind_analysis(k);  // predict_base, analysis_samples
}
