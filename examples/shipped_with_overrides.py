"""A shipped scenario with three overrides, validated by the same schema as the TOML, and its
checks printed."""

from __future__ import annotations

import freefloat

sc = freefloat.load("seed-line").replace(
    duration=9.0,                                               # [s]
    trajectory={"duration": 7.0, "offset": [-0.6, 0.4, 0.3]},   # [s], [m] world
    physics={"timestep": 5e-4},                                 # [s]
)
res = freefloat.run(sc)
print(f"{sc.name}: {res.status}, passed = {res.passed}")
for name, c in res.checks.items():
    bound = ">=" if c.at_least else "<="
    print(f"  {'PASS' if c.passed else 'FAIL'}  {name:30s} {c.value:10.3e} {bound} "
          f"{c.tolerance:.1e} {c.unit}")
raise SystemExit(0 if res.passed else 1)
