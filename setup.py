"""The compiled kernel (``freefloat.controller._kernel``): everything else is in pyproject.toml.

Built by every ``pip install`` (editable or wheel) from ``kernel/`` with nanobind and
Pinocchio's and Eigen's headers, all from the package index (``[build-system] requires``);
Pinocchio is used header-only, so the extension links no libpinocchio and needs no rpath. The
build is optional: without a C++17 compiler the install still succeeds and the pure-Python path
runs (``freefloat.controller.kernel.status()`` says why). ``FREEFLOAT_BUILD_KERNEL=0`` skips it
on purpose.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import sysconfig
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

# the defines Pinocchio's CMake config exports (pinocchioTargets.cmake, pinocchio_headers)
PINOCCHIO_DEFINES = [("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
                     ("BOOST_MPL_LIMIT_LIST_SIZE", "30"), ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
                     ("BOOST_FUSION_INVOKE_MAX_ARITY", "12")]


def _mujoco_include() -> Path | None:
    """The headers of the mujoco wheel in the build environment (``mujoco/include``), for the
    C++ loop (kernel/loop.hpp); None: the kernel is built without it (the Python loop runs)."""
    spec = importlib.util.find_spec("mujoco")
    if spec is None or not spec.submodule_search_locations:
        return None
    inc = Path(next(iter(spec.submodule_search_locations)), "include")
    return inc if (inc / "mujoco" / "mujoco.h").is_file() else None


def _cmeel_include() -> Path:
    """cmeel.prefix/include of the build environment (libpinocchio, cmeel-boost, cmeel-eigen
    install their headers there)."""
    roots = [*sys.path, sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]]
    for root in roots:
        inc = Path(root or ".", "cmeel.prefix", "include")
        if (inc / "pinocchio" / "multibody.hpp").is_file() and (inc / "eigen3").is_dir():
            return inc
    raise FileNotFoundError("Pinocchio and Eigen headers (cmeel.prefix/include) not found: "
                            "install libpinocchio and cmeel-eigen in the build environment")


def _cpu_count() -> int:
    """The CPUs this process may run on (the CI runner's 2, not the host's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # no sched_getaffinity (macOS)
        return os.cpu_count() or 1


class BuildKernel(build_ext):
    """Finds the headers at build time (they live in the isolated build environment) and
    compiles the kernel's units in parallel (``-j``/``--parallel``; default: one job per CPU)."""

    def finalize_options(self) -> None:
        super().finalize_options()
        if not self.parallel:
            self.parallel = _cpu_count()

    def _compile_parallel(self, compile_serial):
        """``compiler.compile`` one source per job: setuptools' ``parallel`` builds extensions
        side by side, not the sources of one extension (the kernel is one extension of several
        translation units, four of them with Pinocchio's headers: ~1-2 min of CPU each)."""
        jobs = self.parallel if isinstance(self.parallel, int) and self.parallel > 0 else 1

        def compile_sources(sources, *args, **kwargs):
            if jobs == 1 or len(sources) < 2:
                return compile_serial(sources, *args, **kwargs)
            with ThreadPoolExecutor(max_workers=jobs) as pool:
                parts = list(pool.map(lambda s: compile_serial([s], *args, **kwargs), sources))
            return [obj for objs in parts for obj in objs]  # in the order of the sources

        return compile_sources

    def build_extension(self, ext: Extension) -> None:
        try:
            import nanobind

            inc = _cmeel_include()
        except (ImportError, FileNotFoundError) as exc:
            print(f"freefloat: the compiled kernel is not built ({exc}); the Python path "
                  "will run", file=sys.stderr)
            return
        ext.include_dirs += [str(inc), str(inc / "eigen3"), nanobind.include_dir(),
                             str(Path(nanobind.include_dir()).parent / "ext" / "robin_map"
                                 / "include"), nanobind.source_dir()]
        mj = _mujoco_include()
        if mj is not None:  # the loop calls the libmujoco that `import mujoco` loaded (dlopen)
            ext.include_dirs.append(str(mj))
            ext.define_macros.append(("FREEFLOAT_WITH_MUJOCO", None))
        else:
            print("freefloat: mujoco headers not found in the build environment; the kernel is "
                  "built without its C++ loop", file=sys.stderr)
        compile_serial = self.compiler.compile
        self.compiler.compile = self._compile_parallel(compile_serial)
        try:
            super().build_extension(ext)
        finally:
            self.compiler.compile = compile_serial


KERNEL = Extension(
    "freefloat.controller._kernel",
    # one unit per part (kernel/bindings.hpp: which binds what), compiled in parallel: the
    # longest first (kernel_model, bind_analysis: Pinocchio's algorithms; nanobind's own sources)
    sources=["kernel/kernel_model.cpp", "kernel/bind_analysis.cpp", "kernel/nanobind_core.cpp",
             "kernel/dynamics.cpp",
             "kernel/bind_loop.cpp", "kernel/bind_model.cpp", "kernel/bind_state.cpp",
             "kernel/bind_target.cpp", "kernel/bind_samples.cpp", "kernel/module.cpp"],
    # the headers the units include: all rebuilt when one changes (MANIFEST.in ships them)
    depends=["kernel/common.hpp", "kernel/kernel_model.hpp", "kernel/jstar.hpp",
             "kernel/pybuf.hpp", "kernel/analysis.hpp", "kernel/loop.hpp", "kernel/state.hpp",
             "kernel/bindings.hpp", "kernel/tick_controller.hpp", "kernel/dynamics.hpp",
             "kernel/task_tick.hpp", "kernel/linalg.hpp", "kernel/mjlib.hpp",
             "controller/include/freefloat_controller.h"],
    define_macros=[*PINOCCHIO_DEFINES, ("NDEBUG", None), ("NB_COMPACT_ASSERTIONS", None)],
    # -O3: 15 % less J* at 50 joints than -O2 (measured); no -march: the wheel runs on any
    # x86-64, Eigen keeps its default alignment, and no FMA contraction changes the rounding
    extra_compile_args=["-std=c++17", "-O3", "-fvisibility=hidden", "-fno-strict-aliasing",
                        "-g0"],
    extra_link_args=["-s"],
    libraries=["dl"],  # dlopen of the loaded libmujoco (kernel/loop.hpp)
    language="c++",
    optional=True,  # a failed compile warns and installs the Python path
)

setup(ext_modules=[] if os.environ.get("FREEFLOAT_BUILD_KERNEL", "1") == "0" else [KERNEL],
      cmdclass={"build_ext": BuildKernel})
