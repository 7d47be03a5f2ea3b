"""Benchmark entry point: ``python benchmarks/run.py [--short] [--json]`` (same as
``freefloat bench``). The measurements live in :mod:`validation.tools.bench`: raw engine calls, J*,
the closed loop with and without recording, start-up and the CLI run, each as a median and as
a ratio to the raw RK4 ``mj_step`` of the same run."""

from __future__ import annotations

import sys

from freefloat.validation.tools.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
