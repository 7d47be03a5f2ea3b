"""Flight code in the loop (issue 29): controllers in C through the ABI of
``freefloat_controller.h``, built here from their source with the system C compiler.

- the examples reproduce their Python twins: the resolved-rate controller with its own J* (C,
  libc only) against the built-in gjm_rmrc (Pinocchio's J*), the joint PD against the built-in
  ``prescribed`` (rates) and examples/joint_pd.py (torques);
- the compiled loop calls the library with no Python per tick (provenance ``compiled
  (library)``) and its run is bitwise the Python loop's (ctypes) run of the same library;
- every way a library can be wrong is named: missing file, missing symbol, another ABI
  version, a failing init, a non-zero status at tick k, NaN commands, a kind switch.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_refused, shipped_scenario_text

from freefloat.controller import kernel
from freefloat.controller.shared_library import include_dir
from freefloat.validation.model.actuation import TORQUE
from freefloat.validation.run.prepare import prepare
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.run.simulate import Simulation
from freefloat.validation.scenario import parse_scenario, resolve_scenario

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
CC = shutil.which("cc") or shutil.which("gcc")
LOOP = kernel.available() and hasattr(kernel._kernel, "Loop")

pytestmark = [pytest.mark.skipif(CC is None, reason="no C compiler (cc) on this machine"),
              pytest.mark.usefixtures("default_kernel_mode")]


def build(src: Path, out: Path, *defines: str) -> Path:
    """``src`` compiled as the README says (C99, -O2, only libc/libm and the header)."""
    cmd = [CC, "-std=c99", "-O2", "-Wall", "-Werror", "-shared", "-fPIC", f"-I{include_dir()}",
           *defines, str(src), "-o", str(out), "-lm"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    return out


@pytest.fixture(scope="module")
def libs(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("clibs")
    return {name: build(EXAMPLES / "c" / f"{name}.c", d / f"lib{name}.so")
            for name in ("resolved_rate", "joint_pd")}


def library_scenario(name: str, lib: Path, params: dict[str, float], drop: tuple[str, ...] = ()
                     ) -> str:
    """The shipped scenario ``name`` with its controller replaced by the library."""
    lines, out, in_ctl = shipped_scenario_text(name).splitlines(), [], False
    for ln in lines:
        head = ln.strip()
        if head.startswith("["):
            in_ctl = head == "[controller]"
            out.append(ln)
            if in_ctl:
                out.append('type = "shared_library"')
                out.append(f'library = "{lib}"')
            continue
        key = head.split("=")[0].strip()
        if in_ctl and (key in ("type", *drop) or key in params):
            continue
        out.append(ln)
    out.append("[controller.params]")
    out += [f"{k} = {json.dumps(v)}" for k, v in params.items()]  # TOML for these types
    return "\n".join(out) + "\n"


def _values(summary: dict) -> dict[str, float]:
    return {k: c["value"] for k, c in summary["checks"].items() if c.get("value") is not None}


@pytest.mark.skipif(not LOOP, reason="kernel loop not built")
def test_c_resolved_rate_with_its_own_jstar_reproduces_gjm_rmrc(libs, tmp_path):
    """The C controller computes J* from the masses it is handed (its own code, no Pinocchio):
    every check value equals the built-in's to the rounding of two J* routes. Measured: the
    tracking error 0.6473555773669 mm against 0.6473555773667 mm (4e-13 relative); the
    momentum checks are both RK4's ~1e-11 residue, whose last digits follow the rounding."""
    text = library_scenario("seed-line", libs["resolved_rate"], {"gain_position": 10.0},
                            drop=("gain_position", "task"))
    sc = parse_scenario(text, tmp_path / "seed-line-c.toml")
    c = run_scenario(sc, tmp_path / "c")
    b = run_scenario(resolve_scenario("seed-line"), tmp_path / "builtin")
    assert c.summary["provenance"]["kernel"]["loop"] == "compiled (library)"
    assert c.passed and b.passed
    vc, vb = _values(c.summary), _values(b.summary)
    # the library is handed a state (the built-in's kernel tick reads qpos itself): judged too
    assert vc.keys() == vb.keys() | {"state_handed"}
    assert c.summary["checks"]["state_handed"]["passed"]
    # the hand's motion itself: two J* of the same masses agree to ~1e-15 per tick, so the
    # millimetre-size tracking error agrees to ~1e-12 relative; 1e-9 leaves the integrator's
    # amplification of that rounding over 12 000 steps
    assert vc["tracking_error"] == pytest.approx(vb["tracking_error"], rel=1e-9)
    # RK4 residues (~1e-11 of the exchanged momentum): the same order, not the same digits
    for k in ("linear_momentum_rel", "angular_momentum_rel"):
        assert vc[k] < 1e-11 and vc[k] == pytest.approx(vb[k], rel=0.2), k


@pytest.mark.skipif(not LOOP, reason="kernel loop not built")
@pytest.mark.parametrize(("name", "params", "drop"), [
    ("seed-line-momentum", {"gain_position": 10.0}, ("gain_position", "task")),
    ("planar-2dof-loop", {"kp": 5.0}, ("joint_gain",)),
])
def test_the_compiled_loop_calls_the_library_bitwise_as_the_python_loop(libs, tmp_path, name,
                                                                      params, drop):
    """No Python per tick (``compiled (library)``), and the same run as the Python loop calling
    the same library through ctypes: every buffer bitwise, the diagnostics and the states it
    was handed too."""
    lib = libs["joint_pd" if "kp" in params else "resolved_rate"]
    sc = parse_scenario(library_scenario(name, lib, params, drop), tmp_path / f"{name}.toml")
    sc = sc.with_overrides(duration=2.0)
    runs = []
    for compiled in (False, True):
        sim = Simulation(prepare(sc), compiled=compiled)
        assert sim.loop_path == ("compiled (library)" if compiled else "python")
        runs.append(sim.run())
    a, b = runs
    assert (a.status, a.steps) == (b.status, b.steps) == ("completed", a.steps)
    for f in ("t", "qpos", "qvel", "ctrl", "handed"):
        assert np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True), f
    assert a.diagnostics.names() == b.diagnostics.names() != []
    for k in a.diagnostics.names():
        assert np.array_equal(a.diagnostics.column(k), b.diagnostics.column(k)), k


def test_c_joint_pd_at_rate_level_is_bitwise_the_builtin_prescribed(libs, tmp_path):
    """qd = qd_ref + kp (q_ref - q): the same three operations per joint in C and numpy."""
    sc = parse_scenario(library_scenario("planar-2dof-loop", libs["joint_pd"], {"kp": 5.0},
                                         ("joint_gain",)), tmp_path / "pd.toml")
    c = Simulation(prepare(sc.with_overrides(duration=3.0))).run()
    b = Simulation(prepare(resolve_scenario("planar-2dof-loop").with_overrides(
        duration=3.0))).run()
    for f in ("qpos", "qvel", "ctrl"):
        assert np.array_equal(getattr(c, f), getattr(b, f)), f


def test_c_joint_pd_at_torque_level_is_bitwise_its_python_twin(libs, tmp_path):
    """tau = kp (q_ref - q) + kd (qd_ref - qd) drives the motors (the first command's kind
    picks them) exactly as examples/joint_pd.py does."""
    import sys

    sys.path.insert(0, str(EXAMPLES))
    try:
        from joint_pd import JointPD
    finally:
        sys.path.remove(str(EXAMPLES))
    params = {"mode": 1, "kp": 60.0, "kd": 12.0}
    text = library_scenario("planar-2dof-loop-torque", libs["joint_pd"], params,
                            ("kp", "kv"))
    sc = parse_scenario(text, tmp_path / "pdt.toml").with_overrides(duration=3.0)
    c = Simulation(prepare(sc)).run()
    twin = parse_scenario(library_scenario("planar-2dof-loop-torque", libs["joint_pd"],
                                           {"kp": 60.0, "kd": 12.0}, ("kp", "kv")),
                          tmp_path / "twin.toml").with_overrides(duration=3.0)
    tw = Simulation(prepare(twin, JointPD)).run()  # built as JointPD(robot, kp=60, kd=12)
    assert c.drive == tw.drive == TORQUE
    for f in ("qpos", "qvel", "ctrl"):
        assert np.array_equal(getattr(c, f), getattr(tw, f)), f
    assert np.array_equal(c.diagnostics.column("error_max"), tw.diagnostics.column("error_max"))


def test_run_and_check_through_the_cli(libs, tmp_path, freefloat):
    """``freefloat run`` and ``freefloat check`` of a scenario naming the library (relative to
    the scenario file), and ``--controller lib.so`` on a shipped scenario."""
    work = tmp_path / "flight"
    (work / "build").mkdir(parents=True)
    shutil.copy(libs["resolved_rate"], work / "build" / "librr.so")
    text = library_scenario("seed-line", Path("build/librr.so"), {"gain_position": 10.0},
                            ("gain_position", "task"))
    (work / "seed-line-c.toml").write_text(text)
    p = freefloat("run", str(work / "seed-line-c.toml"), "--out", str(tmp_path / "o"),
                  "--quiet", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["provenance"]["kernel"]["loop"] == "compiled (library)"
    assert s["controller"]["type"] == "shared_library"
    p = freefloat("check", str(work / "seed-line-c.toml"), "--quiet", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    p = freefloat("run", "planar-2dof-loop", "--controller", str(libs["joint_pd"]), "--out",
                  str(tmp_path / "o2"), "--quiet", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    s = json.loads((tmp_path / "o2" / "summary.json").read_text())
    assert s["controller"]["library"] == str(libs["joint_pd"])


FAULTY = textwrap.dedent('''
    #include <math.h>
    #include <stdio.h>
    #include "freefloat_controller.h"
    #ifndef ABI
    #define ABI FREEFLOAT_CONTROLLER_ABI_VERSION
    #endif
    uint32_t freefloat_controller_abi_version(void) { return ABI; }
    int32_t freefloat_controller_init(const ff_description *d, void **inst,
                                      ff_diagnostic_names *names, char *msg, size_t size) {
      (void)names;
      if (ff_param(d, "fail_init", 0)) { snprintf(msg, size, "no star tracker"); return 9; }
      *inst = (void *)d;
      return FF_OK;
    }
    int32_t freefloat_controller_step(void *inst, const ff_input *in, ff_output *out) {
      const ff_description *d = inst;
      const int k = (int)ff_param(d, "at", 5), what = (int)ff_param(d, "what", 0);
      for (int j = 0; j < d->n_joints; ++j) out->command[j] = 0;
      if (in->tick == k && what == 0) {
        snprintf(out->message, FF_MESSAGE_SIZE, "attitude estimate lost");
        return 7;
      }
      if (in->tick == k && what == 1) out->command[1] = NAN;
      if (in->tick >= k && what == 2) out->kind = FF_COMMAND_TORQUES;
      return FF_OK;
    }
    #ifndef NO_TERMINATE
    void freefloat_controller_terminate(void *inst) { (void)inst; }
    #endif
''')


@pytest.fixture(scope="module")
def faulty(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("faulty")
    src = d / "faulty.c"
    src.write_text(FAULTY)
    return {"ok": build(src, d / "libfaulty.so"),
            "abi": build(src, d / "libabi.so", "-DABI=99"),
            "noterm": build(src, d / "libnoterm.so", "-DNO_TERMINATE")}


def _case(tmp_path: Path, lib: Path, params: dict) -> Path:
    text = library_scenario("seed-line", lib, params, ("gain_position", "task")).replace(
        "duration = 12.0", "duration = 0.5").replace("start_time = 1.0", "start_time = 0.0")
    text = text.replace("duration = 10.0", "duration = 0.4")  # the hand line: 0.4 s
    path = tmp_path / "faulty.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(("which", "params", "patterns"), [
    ("missing", {}, [r"\[controller\.library \(line \d+\)\]", "no such file", "build it"]),
    ("noterm", {}, ["does not export freefloat_controller_terminate", "C linkage"]),
    ("abi", {}, ["ABI version 99", "speaks version 1", "rebuild it against"]),
    ("ok", {"fail_init": 1}, ["init returned status 9: no star tracker"]),
])
def test_a_library_that_cannot_be_used_is_refused_before_the_run(faulty, tmp_path, freefloat,
                                                                which, params, patterns):
    lib = tmp_path / "nowhere.so" if which == "missing" else faulty[which]
    path = _case(tmp_path, lib, params)
    p = freefloat("run", str(path), "--out", str(tmp_path / "o"), "--quiet", cwd=tmp_path)
    assert_refused(p, str(path), *patterns)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("compiled", [False, True] if LOOP else [False])
@pytest.mark.parametrize(("what", "message"), [
    (0, "freefloat_controller_step returned status 7 at tick 5 (t = 0.005 s): attitude "
        "estimate lost"),
    (1, "returned non-finite joint rates [0.0, nan, 0.0]"),
    (2, "returned joint torques after joint rates"),
])
def test_a_failing_step_ends_the_run_at_its_tick_on_both_loops(faulty, tmp_path, what, message,
                                                               compiled):
    sc = parse_scenario(_case(tmp_path, faulty["ok"], {"at": 5, "what": what}).read_text(),
                        tmp_path / "f.toml")
    sim = Simulation(prepare(sc), compiled=compiled)
    raw = sim.run()
    assert raw.status == "controller_error"
    assert raw.controller_error["tick"] == 5
    assert message in raw.controller_error["error"], raw.controller_error


def test_the_ctypes_mirror_has_the_header_s_layout(tmp_path):
    """Every field of the four structs at the offset and of the size the C compiler gives the
    header (the ABI the Python loop speaks is the one the library was compiled against)."""
    from freefloat.controller import shared_library as sl

    structs = {"ff_description": sl.Description, "ff_input": sl.Input, "ff_output": sl.Output,
               "ff_diagnostic_names": sl.DiagnosticNames}
    lines = ['#include <stdio.h>', '#include "freefloat_controller.h"', "int main(void) {"]
    for cname, py in structs.items():
        lines.append(f'  printf("{cname} size %zu\\n", sizeof({cname}));')
        for field, _ in py._fields_:
            lines.append(f'  printf("{cname} {field} %zu %zu\\n", offsetof({cname}, {field}), '
                         f'sizeof((({cname} *)0)->{field}));')
    lines.append('  printf("abi %u\\n", FREEFLOAT_CONTROLLER_ABI_VERSION);\n  return 0;\n}')
    src = tmp_path / "layout.c"
    src.write_text("\n".join(lines) + "\n")
    exe = tmp_path / "layout"
    p = subprocess.run([CC, "-std=c99", "-Wall", "-Werror", f"-I{include_dir()}", str(src), "-o",
                        str(exe)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split("\n")
    seen = 0
    for ln in filter(None, out):
        parts = ln.split()
        if parts[0] == "abi":
            assert int(parts[1]) == sl.ABI_VERSION
            continue
        py = structs[parts[0]]
        if parts[1] == "size":
            assert int(parts[2]) == __import__("ctypes").sizeof(py), parts[0]
            continue
        f = getattr(py, parts[1])
        assert (f.offset, f.size) == (int(parts[2]), int(parts[3])), (parts[0], parts[1])
        seen += 1
    assert seen == sum(len(py._fields_) for py in structs.values())


def test_params_reach_init_typed_and_as_json(tmp_path):
    """[controller.params] as typed scalars (ff_param) and the whole table as JSON, strings and
    arrays included; a library can refuse what it does not understand, by name."""
    src = tmp_path / "echo.c"
    src.write_text(textwrap.dedent('''
        #include <stdio.h>
        #include <string.h>
        #include "freefloat_controller.h"
        uint32_t freefloat_controller_abi_version(void) { return FREEFLOAT_CONTROLLER_ABI_VERSION; }
        int32_t freefloat_controller_init(const ff_description *d, void **inst,
                                          ff_diagnostic_names *names, char *msg, size_t size) {
          (void)inst; (void)names;
          snprintf(msg, size, "gain=%g has_x=%d flag=%g json=%s", ff_param(d, "gain", -1),
                   ff_has_param(d, "x"), ff_param(d, "flag", -1), d->params_json);
          return 1;  /* refuse, to show what init saw */
        }
        int32_t freefloat_controller_step(void *i, const ff_input *in, ff_output *o) {
          (void)i; (void)in; (void)o; return 0; }
        void freefloat_controller_terminate(void *i) { (void)i; }
    '''))
    lib = build(src, tmp_path / "libecho.so")
    text = library_scenario("seed-line", lib, {"gain": 2.5, "flag": True, "mode": "fast",
                                               "weights": [1.0, 2.0]}, ("gain_position", "task"))
    from freefloat.validation.errors import ScenarioError

    with pytest.raises(ScenarioError) as exc:
        prepare(parse_scenario(text, tmp_path / "echo.toml"))
    msg = str(exc.value)
    assert "init returned status 1: gain=2.5 has_x=0 flag=1 json=" in msg
    assert '{"flag": true, "gain": 2.5, "mode": "fast", "weights": [1.0, 2.0]}' in msg


def test_flight_code_under_sensing_and_delays(libs, tmp_path):
    """The C controller flown on sensed state (seed-line-sensed's noisy, biased, one-tick-late
    sensors, the command a tick late): the compiled loop hands the library the sensed state
    with no Python per tick, bitwise as the Python loop (ctypes) does; every physics check
    judges the plant, sensor_noise and command_latency the timing; the hand stays within its
    bound."""
    text = library_scenario("seed-line-sensed", libs["resolved_rate"], {"gain_position": 10.0},
                            ("gain_position", "task"))
    sc = parse_scenario(text, tmp_path / "sensed-c.toml")
    r = run_scenario(sc, tmp_path / "o")
    assert r.summary["provenance"]["kernel"]["loop"] == "compiled (library)"
    assert r.passed, {n: c for n, c in r.summary["checks"].items() if not c["passed"]}
    for name in ("sensor_noise", "command_latency", "tracking_error", "angular_momentum_rel"):
        assert name in r.summary["checks"], name
    short = sc.with_overrides(duration=1.5)
    a = Simulation(prepare(short), compiled=False).run()
    b = Simulation(prepare(short), compiled=True).run()
    for f in ("qpos", "qvel", "ctrl", "handed", "commanded"):
        assert np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True), f
