"""freefloat validation harness: MuJoCo in the loop, analytic comparison, outputs, CLI.

The folders follow the stages of one run:

- :mod:`.scenario`: what the user asks (every key declared once); ``scenarios/`` the shipped ones;
- :mod:`.model`: model intake (one file, two engines, the refusals);
- :mod:`.run`: prepare, the loops, the runner;
- :mod:`.analysis`: samples and analytic predictions from the buffers;
- :mod:`.checks`: the checks registry (pass or fail);
- :mod:`.results`: summary and parquet, written atomically;
- :mod:`.view`: Rerun, reports, figures;
- :mod:`.studies`: convergence, stiffness, campaigns (``campaigns/`` the shipped ones);
- :mod:`.tools`: the CLI and the benchmark.

Modules that lived at the top of this package before the stage folders are still importable by
their old names (:mod:`._moved`).
"""

from freefloat.validation import _moved

_moved.install()
