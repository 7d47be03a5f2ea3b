"""A command imports only what it needs (the cold start of ``freefloat run``, issue 30): checked
by the modules a fresh interpreter holds afterwards, never by timing anything.

What is heavy at start-up (measured with ``python -X importtime`` on the 2-core machine, bytecode
cached): Rerun ~0.35 s (its ~560 modules, attrs classes), matplotlib ~0.3 s, pyarrow ~0.05 s
and ``pyarrow.compute`` another ~0.045 s (its kernels' docstrings are parsed at import), MuJoCo
~0.2 s, Pinocchio ~0.06 s. ``freefloat bench --cold-start`` times the whole process.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

HEAVY = ("matplotlib", "pyarrow", "rerun", "mujoco", "pinocchio", "scipy", "pandas", "ray")


def _modules_after(code: str, *args: str) -> dict[str, list[str]]:
    """Run ``code`` in a fresh interpreter; the heavy packages it imported, and the
    submodules of pyarrow, as JSON from its last line."""
    probe = textwrap.dedent(code) + textwrap.dedent(f"""
        import json, sys
        heavy = sorted({{m.split(".")[0] for m in sys.modules}} & set({HEAVY!r}))
        pa = sorted(m for m in sys.modules if m.startswith("pyarrow."))
        print(json.dumps({{"heavy": heavy, "pyarrow": pa}}))
        """)
    p = subprocess.run([sys.executable, "-c", probe, *args], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_the_cli_module_imports_no_engine_or_library():
    """The console script's module: argparse and numpy only (every command imports what it
    needs in its own function)."""
    got = _modules_after("import freefloat.validation.tools.cli")
    assert got["heavy"] == [], got


def test_the_parser_needs_no_engine_nor_recording():
    """``freefloat --help``, ``list``, ``view`` build the parser: Pinocchio comes with the
    kernel's --kernel choices (freefloat.controller.kernel), never MuJoCo, Rerun, pyarrow or
    matplotlib."""
    got = _modules_after("""
        from freefloat.validation.tools.cli import build_parser
        build_parser()
        """)
    assert set(got["heavy"]) <= {"pinocchio"}, got


def test_a_run_without_recording_never_imports_rerun(tmp_path):
    """``freefloat check`` (no --out) runs without a recording: no Rerun in its workers, no
    matplotlib; pyarrow only because the outputs are written here (parquet)."""
    got = _modules_after("""
        import sys
        from pathlib import Path
        from freefloat.validation.run.runner import run_scenario
        from freefloat.validation.scenario import resolve_scenario
        sc = resolve_scenario("seed-line").with_overrides(duration=0.05)
        assert run_scenario(sc, Path(sys.argv[1]), record=False).passed
        """, str(tmp_path / "run"))
    assert set(got["heavy"]) == {"mujoco", "pinocchio", "pyarrow"}, got


def test_a_recorded_run_reads_its_recording_back_without_pyarrow_compute(tmp_path):
    """``freefloat run`` with its recording: no matplotlib (the report draws, not the run),
    and the read-back check decodes the .rrd through Rerun's reader and pyarrow's arrays
    alone, without ``pyarrow.compute`` (whose import cost more than the read-back itself)."""
    got = _modules_after("""
        import sys
        from freefloat.validation.tools.cli import main
        rc = main(["run", "seed-line", "--duration", "0.05", "--quiet", "--out", sys.argv[1]])
        assert rc == 0, rc
        """, str(tmp_path / "run"))
    assert "matplotlib" not in got["heavy"] and "rerun" in got["heavy"], got
    assert "pyarrow.compute" not in got["pyarrow"], got
