"""Studies: many runs of the same harness, answering one question each.

- :mod:`.converge`: a scenario at a ladder of timesteps and integrators;
- :mod:`.stiffness`: what the quasi-rigid assumption costs against the arm's stiffness;
- :mod:`.campaign`: sweeps, dispersions and model mismatch over many runs (pool or Ray).

A new study is a module here that calls :func:`freefloat.validation.run.runner.run_scenario`.
"""
