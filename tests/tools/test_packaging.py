"""Packaging: one import name (`freefloat`), nothing generic at the top of site-packages, every
imported distribution declared, and the controller package free of MuJoCo.

Why: `controller`, `validation` and `models` exist as distributions on the package index; a
dummy one installed after freefloat overwrote `models/__init__.py` and `freefloat run` crashed.
The wheel test builds the real wheel from a copy of the tracked files (nothing is installed).
"""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
import zipfile
from importlib import metadata
from pathlib import Path

import pytest
from conftest import BackgroundJob

import freefloat

ROOT = Path(__file__).resolve().parents[2]
FREEFLOAT = str(Path(sys.executable).with_name("freefloat"))
# the `pin` wheel installs `pinocchio` under its cmeel prefix (reached through a .pth file), so
# its RECORD does not list a top-level `pinocchio` and packages_distributions() cannot see it
NOT_IN_RECORD = {"pinocchio": "pin"}
GENERIC = ("controller", "validation", "models", "tests", "benchmarks")


def _wheel_command(workdir: Path) -> list[str]:
    """Copy the tracked (and untracked, not ignored) files to ``workdir/src``; the command that
    builds their wheel into ``workdir/wheel`` as a user's pip does (isolated build environment,
    the kernel compiled by setup.py)."""
    src = workdir / "src"
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT,
                           capture_output=True, text=True, check=True).stdout.split()
    for f in files:
        if (ROOT / f).is_file():
            (src / f).parent.mkdir(parents=True, exist_ok=True)
            (src / f).write_bytes((ROOT / f).read_bytes())
    return [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w",
            str(workdir / "wheel"), str(src)]


# the build (~1 min of the 2-core machine's time, mostly the kernel's compile) runs in the
# background from the start of the session (tests/conftest.py: BackgroundJob)
WHEEL_BUILD = BackgroundJob("wheel_names", _wheel_command, timeout=900)


@pytest.fixture(scope="module")
def wheel_names() -> list[str]:
    p, workdir = WHEEL_BUILD.result()
    assert p.returncode == 0, p.stderr[-3000:]
    (whl,) = (workdir / "wheel").glob("freefloat-*.whl")
    with zipfile.ZipFile(whl) as z:
        return z.namelist()


def test_wheel_has_one_top_level_package(wheel_names):
    tops = {n.split("/")[0] for n in wheel_names}
    assert not tops & set(GENERIC), sorted(tops)
    assert {t for t in tops if not t.endswith((".dist-info", ".data"))} == {"freefloat"}
    # the data the package needs at run time travels with it
    for f in ("freefloat/models/seed_3dof.xml", "freefloat/models/README.md",
              "freefloat/validation/scenarios/seed-line.toml", "freefloat/controller/robot.py",
              "freefloat/__init__.py"):
        assert f in wheel_names, f
    # the compiled kernel travels with the wheel (setup.py builds it; ~1 min of the 2-core
    # machine's time: the build this test makes is the one a user's pip makes)
    assert any(n.startswith("freefloat/controller/_kernel.") and n.endswith(".so")
               for n in wheel_names), sorted(n for n in wheel_names if "controller" in n)


def test_version_everywhere():
    p = subprocess.run([FREEFLOAT, "--version"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0
    assert p.stdout.strip() == f"freefloat {freefloat.__version__}"
    assert metadata.version("freefloat") == freefloat.__version__


def test_user_modules_named_like_ours_do_not_shadow(tmp_path):
    """A user's own models.py / controller.py / validation.py beside a script is theirs."""
    for name in ("models", "controller", "validation"):
        (tmp_path / f"{name}.py").write_text("raise ImportError('the user module was imported')\n")
    script = ("import freefloat.models as m, freefloat.validation.tools.cli, "
              "freefloat.controller.rmrc\n"
              "print(m.MODELS_DIR)\n")
    p = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert Path(p.stdout.strip(), "seed_3dof.xml").is_file()


def test_controller_package_never_loads_mujoco():
    """The README's boundary: the analytic side runs on a robot without MuJoCo."""
    code = ("import pkgutil, importlib, sys, freefloat.controller as c\n"
            "for mod in pkgutil.walk_packages(c.__path__, 'freefloat.controller.'):\n"
            "    importlib.import_module(mod.name)\n"
            "bad = sorted(m for m in sys.modules if m == 'mujoco' or m.startswith('mujoco.'))\n"
            "print(len([m for m in sys.modules if m.startswith('freefloat.controller.')]))\n"
            "sys.exit(f'mujoco loaded: {bad}' if bad else 0)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr + p.stdout
    assert int(p.stdout.strip()) >= 4  # the walk really imported the controller modules


def _imported_top_modules() -> set[str]:
    names: set[str] = set()
    for folder in ("controller", "validation", "models", "freefloat"):
        for f in (ROOT / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(f.read_text(), str(f))):
                if isinstance(node, ast.Import):
                    names |= {a.name.split(".")[0] for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names.add(node.module.split(".")[0])
    return names


def test_every_imported_distribution_is_declared():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    # an optional extra's distribution (ray: imported only by `--ray`, with an ImportError
    # message naming the extra) counts as declared; the test/dev tools do not
    deps = project["dependencies"] + [d for extra, ds in project["optional-dependencies"].items()
                                      if extra not in ("test", "dev") for d in ds]
    declared = {d.split(">")[0].split("<")[0].split("=")[0].split("[")[0].strip().lower()
                for d in deps}
    dist_of = metadata.packages_distributions()
    missing = {}
    for mod in _imported_top_modules() - {"freefloat"}:
        if mod in sys.stdlib_module_names:
            continue
        dists = {d.lower() for d in dist_of.get(mod, [])} or \
            ({NOT_IN_RECORD[mod]} if mod in NOT_IN_RECORD else set())
        assert dists, f"{mod!r} is imported but no installed distribution provides it"
        if not dists & declared:
            missing[mod] = sorted(dists)
    assert not missing, f"imported but not declared in pyproject dependencies: {missing}"
