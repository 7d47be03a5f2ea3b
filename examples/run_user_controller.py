"""Run the user controller of damped_jstar.py from Python: once through its scenario file, once
on the shipped seed-line with the controller passed as an object. Prints every check."""

from __future__ import annotations

from pathlib import Path

from damped_jstar import DampedJStar

import freefloat

HERE = Path(__file__).resolve().parent


def show(res: freefloat.Result) -> None:
    print(f"{res.summary['scenario']}: {res.status}, passed = {res.passed}")
    for name, c in res.checks.items():
        print(f"  {'PASS' if c.passed else 'FAIL'}  {name:30s} {c.value:10.3e} {c.unit}")


res_file = freefloat.run(HERE / "user-controller.toml")  # the entry in the TOML
show(res_file)
seed = freefloat.load("seed-line")
res_api = freefloat.run(seed, controller=DampedJStar)  # the class: built with the robot
show(res_api)
sigma = res_api.timeseries.column("ctl_sigma_min").to_numpy()
print(f"the controller's own diagnostic: min sigma(J*) = {sigma.min():.3f} m/rad")
raise SystemExit(0 if res_file.passed and res_api.passed else 1)
