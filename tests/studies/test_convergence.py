"""Integrator convergence: observed orders of the base attitude and momentum errors (linear and
angular momentum stacked, and each on its own).

Theory: RK4 is 4th order, Euler / implicit / implicitfast 1st order, for a smooth ODE. The
servo command is a zero-order hold; refreshing it every physics step would make every scheme
first order (the hold itself is O(dt)), so the study holds the command rate at 100 Hz, which
every ladder timestep divides (see validation/studies/converge.py). The seed servos' fastest mode is
~21 1/s at home, so at the coarsest dt = 10 ms, lambda dt = 0.2: inside the asymptotic range.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import pytest
from matplotlib.image import imread

from freefloat.validation.studies.converge import QUANTITIES, convergence_plot, convergence_table
from freefloat.validation.tools.cli import main

RK4_BAND = (3.6, 4.4)  # about 4 where servo dynamics allow (measured 4.06-4.12)
FIRST_ORDER_BAND = (0.9, 1.15)  # Euler, implicit, implicitfast (measured 0.99-1.05)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module", params=[("seed-line", 4.0), ("planar-2dof-loop", 3.0)],
                ids=lambda p: p[0])
def table(request):
    name, duration = request.param
    return convergence_table(name, duration=duration)


def test_observed_orders(table):
    for integ, v in table["integrators"].items():
        rows = " ".join(f"{r['timestep']:.2e}:{r['attitude_error']:.2e}/{r['momentum_error']:.2e}"
                        for r in v["rows"])
        print(f"{table['scenario']} {integ}: attitude order {v['attitude_order']:.2f}, momentum "
              f"order {v['momentum_order']:.2f} (linear {v['linear_momentum_order']:.2f}, "
              f"angular {v['angular_momentum_order']:.2f})  [{rows}]")
        band = RK4_BAND if integ == "RK4" else FIRST_ORDER_BAND
        assert band[0] <= v["attitude_order"] <= band[1], (integ, v)
        assert band[0] <= v["momentum_order"] <= band[1], (integ, v)
        assert band[0] <= v["linear_momentum_order"] <= band[1], (integ, v)
        assert band[0] <= v["angular_momentum_order"] <= band[1], (integ, v)
        assert all(r["status"] == "completed" for r in v["rows"])


def test_rk4_beats_first_order_by_orders_of_magnitude(table):
    rk4 = table["integrators"]["RK4"]["rows"][-1]
    for integ in ("Euler", "implicit", "implicitfast"):
        other = table["integrators"][integ]["rows"][-1]
        assert other["momentum_error"] > 1e3 * rk4["momentum_error"]
        assert other["linear_momentum_error"] > 1e3 * rk4["linear_momentum_error"]
        assert other["angular_momentum_error"] > 1e3 * rk4["angular_momentum_error"]


def test_figure_has_a_panel_per_quantity_and_every_series(table, tmp_path):
    out = convergence_plot(table, tmp_path / "c.svg")
    ids = {g.get("id") for g in ET.parse(out).getroot().iter("{http://www.w3.org/2000/svg}g")}
    for key, _, _ in QUANTITIES:
        assert {f"{key}-{integ}" for integ in table["integrators"]} <= ids
        assert {f"{key}-ylabel", f"{key}-legend"} <= ids


def test_command_refreshed_every_step_makes_rk4_first_order():
    """Why the study holds the command rate: with the servo command refreshed at every physics
    step, the integrated ODE itself changes with dt (zero-order hold over one step), and RK4's
    error against the finest run falls only as O(dt) (measured 1.06)."""
    tab = convergence_table("planar-2dof-loop", duration=3.0, integrators=("RK4",), hold=False)
    order = tab["integrators"]["RK4"]["attitude_order"]
    print(f"RK4 with per-step command refresh: attitude order {order:.2f}")
    assert FIRST_ORDER_BAND[0] <= order <= FIRST_ORDER_BAND[1]


def test_cli_writes_json_and_png(tmp_path):
    out = tmp_path / "conv"
    code = main(["converge", "planar-1dof-sweep", "--duration", "2", "--quick", "--out",
                 str(out)])
    assert code == 0
    tab = json.loads((out / "convergence.json").read_text())
    assert set(tab["integrators"]) == {"RK4", "Euler", "implicit", "implicitfast"}
    assert imread(out / "convergence.png").shape[:2] == (620, 1500)  # (height, width) [px]
    assert main(["converge", "planar-1dof-sweep", "--format", "gif"]) == 2
