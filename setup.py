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


class BuildKernel(build_ext):
    """Finds the headers at build time (they live in the isolated build environment)."""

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
        super().build_extension(ext)


KERNEL = Extension(
    "freefloat.controller._kernel",
    sources=["kernel/freefloat_kernel.cpp", "kernel/nanobind_core.cpp"],
    # the headers freefloat_kernel.cpp includes: rebuilt when they change (MANIFEST.in ships them)
    depends=["kernel/jstar.hpp", "kernel/pybuf.hpp", "kernel/loop.hpp", "kernel/analysis.hpp"],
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
