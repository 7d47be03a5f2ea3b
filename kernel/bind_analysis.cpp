// kernel/bind_analysis.cpp: the binding of the after-loop analysis (kernel/analysis.hpp) as
// methods of Kernel: predict_base (the base-pose prediction over a chunk of physics steps) and
// analysis_samples (the Pinocchio side of the recorded samples).

#include "analysis.hpp"
#include "kernel_model.hpp"

void bind_analysis(nb::class_<Kernel> &k) {
  k.def("predict_base", &analysis::predict_base)
      .def("analysis_samples", &analysis::analysis_samples);
}
