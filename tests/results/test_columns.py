"""Time-series columns are declared once (validation/results/columns.py): unit, frame, description.

Real runs of every shipped scenario (shortened) write only declared columns, and the parquet
file carries each declaration as field metadata."""

from __future__ import annotations

import json

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from freefloat.validation.results import columns
from freefloat.validation.results.columns import Column, UndeclaredColumn, column
from freefloat.validation.results.outputs import TIMESERIES, write_parquet
from freefloat.validation.run.runner import run_scenario
from freefloat.validation.scenario import resolve_scenario, shipped_scenarios

SHIPPED = sorted(shipped_scenarios())
SHORT = 0.3  # [s] simulated: every column appears from the first sample on


@pytest.fixture(scope="module")
def tables(tmp_path_factory) -> dict[str, pa.Table]:
    root = tmp_path_factory.mktemp("columns")
    out = {}
    for name in SHIPPED:
        sc = resolve_scenario(name).with_overrides(duration=SHORT)
        res = run_scenario(sc, root / name, write=True, record=False)
        out[name] = pq.read_table(res.out_dir / TIMESERIES)
    return out


@pytest.mark.parametrize("name", SHIPPED)
def test_every_written_column_is_declared(tables, name):
    table = tables[name]
    for f in table.schema:
        c = column(f.name)  # raises UndeclaredColumn for an undeclared one
        meta = {k.decode(): v.decode() for k, v in (f.metadata or {}).items()}
        assert meta == {"unit": c.unit, "frame": c.frame, "description": c.description}, f.name
    assert json.loads(table.schema.metadata[b"freefloat"])["scenario"] == name


def test_parquet_units_readable_with_pyarrow(tables):
    schema = tables["seed-line"].schema
    unit = {f.name: f.metadata[b"unit"].decode() for f in schema}
    assert unit["t"] == "s"
    assert unit["base_pos_x"] == "m"
    assert unit["q_joint1"] == "rad" and unit["qd_joint1"] == "rad/s"
    assert unit["ctrl_joint2"] == "rad/s"
    assert unit["lin_mom_err_y"] == "kg m/s" and unit["ang_mom_z"] == "N m s"
    assert unit["body_link2_quat_w"] == "1"
    assert schema.field("ang_mom_x").metadata[b"frame"] == b"world"
    assert b"system CoM" in schema.field("ang_mom_x").metadata[b"description"]


@pytest.mark.parametrize("name", SHIPPED)
def test_no_repeated_columns(tables, name):
    """base_disp_* (= base_pos - base_pos[0]) and body_<base>_* (= base_pos/base_quat) are
    gone: the free base's pose is written once."""
    names = tables[name].schema.names
    assert not [n for n in names if n.startswith(("base_disp_", "body_base_"))]
    assert {"base_pos_x", "base_quat_w"} <= set(names)
    assert any(n.startswith("body_") and n.endswith("link1_pos_x") for n in names)  # left_link1


def test_patterns_resolve_with_their_fields():
    assert column("q_joint3") == Column("q_joint3", "rad", "joint", "angle of joint joint3")
    c = column("body_link_2_quat_x")  # a body name with an underscore
    assert (c.unit, c.frame) == ("1", "world")
    assert "body link_2" in c.description and "quaternion x" in c.description
    assert column("ee_vel_pred_z").unit == "m/s" and column("ee_vel_z").unit == "m/s"
    assert column("base_euler_pitch").description.endswith("pitch")


def test_undeclared_column_is_a_clear_error():
    with pytest.raises(UndeclaredColumn, match=r"column 'ee_jerk_x' is not declared: add "
                       r"Column\('ee_jerk_x', unit, frame, description\) to COLUMNS"):
        column("ee_jerk_x")
    with pytest.raises(UndeclaredColumn):
        column("base_pos_q")  # not one of the components


def test_declarations_are_unambiguous():
    """No concrete name of a real run matches two declarations (column() checks); names are
    unique; every unit is a non-empty string."""
    names = [c.name for c in columns.COLUMNS]
    assert len(names) == len(set(names))
    assert all(c.unit and c.frame and c.description for c in columns.COLUMNS)


def test_write_parquet_refuses_an_undeclared_column(tmp_path):
    import numpy as np

    with pytest.raises(UndeclaredColumn, match="mystery"):
        write_parquet(tmp_path / "t.parquet", {"t": np.zeros(2), "mystery": np.ones(2)})
    assert list(tmp_path.iterdir()) == []
