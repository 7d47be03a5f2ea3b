// nanobind's own sources, compiled into the extension (a static build: NB_BUILD only here).
#define NB_BUILD
#include <nb_combined.cpp>
