"""A real public space robot no one in the project wrote: ETS-VII (tests/fixtures/ets_vii/).

The published numbers (ets_vii_published.urdf) are not a rigid body (link_5 violates A + B >= C)
and are refused by name; the corrected URDF (one change, stated in its header) imports to the
committed ets_vii.xml, which passes the per-body identities and the cross-engine identities at
random states, and its scenario moves the hand on a 0.3 m line passing every check with its
default tolerance. With seed-line's gain (10 1/s) the servos are too slow: warned before the run.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import test_cross_engine
from conftest import run_outputs

from freefloat.validation.model.loader import load_model

FIX = Path(__file__).resolve().parents[1] / "fixtures" / "ets_vii"
IMPORT = ("--ee-link", "link_6", "--ee-offset", "0.3", "0", "0", "--bandwidth", "1")


def test_published_numbers_are_refused_by_name(tmp_path, freefloat):
    p = freefloat("import-urdf", str(FIX / "ets_vii_published.urdf"), "-o",
                  str(tmp_path / "x.xml"), *IMPORT)
    assert p.returncode == 2, p.stderr
    # the URDF's own file and line (not a temporary file), the link and the numbers
    assert ("ets_vii_published.urdf:51: link 'link_5': its <inertia> has principal moments "
            "0.03015, 0.599, 0.6688 kg m^2: 0.03015 + 0.599 < 0.6688 violates A + B >= C"
            in p.stderr), p.stderr
    assert "not balanceinertia" in p.stderr and not (tmp_path / "x.xml").exists()


def test_corrected_urdf_imports_to_the_committed_model(tmp_path, freefloat):
    out = tmp_path / "ets_vii.xml"
    p = freefloat("import-urdf", str(FIX / "ets_vii.urdf"), "-o", str(out), *IMPORT)
    assert p.returncode == 0, p.stderr
    assert out.read_text() == (FIX / "ets_vii.xml").read_text()
    lm = load_model(FIX / "ets_vii.xml")
    assert abs(lm.robot.total_mass - 2692.2) < 1e-9
    assert max(max(q.values()) for q in lm.identity.values()) <= 1e-12
    test_cross_engine.test_engines_agree_at_random_states(FIX / "ets_vii.xml")


def test_the_hand_line_passes_with_its_own_default_tolerances(tmp_path, freefloat):
    for f in ("ets_vii.xml", "ets-vii-line.toml"):
        shutil.copy(FIX / f, tmp_path / f)
    assert "[checks]" not in (tmp_path / "ets-vii-line.toml").read_text()
    p = freefloat("run", str(tmp_path / "ets-vii-line.toml"), "--quiet", "--out",
                  str(tmp_path / "run"))
    summary, _ = run_outputs(tmp_path / "run")
    assert p.returncode == 0, {k: v for k, v in summary["checks"].items() if not v["passed"]}
    assert "warning" not in p.stderr and summary["notes"] == []
    assert summary["servo_saturation_intervals"] == []
    assert all(c["default_tolerance"] for c in summary["checks"].values()
               if c.get("default_tolerance") is not None)
    assert summary["checks"]["tracking_error"]["value"] < 2.5e-3  # measured 1.71 mm of 3.0


def test_seed_line_gain_on_etsvii_is_warned_before_the_run(tmp_path, freefloat):
    shutil.copy(FIX / "ets_vii.xml", tmp_path / "ets_vii.xml")
    text = (FIX / "ets-vii-line.toml").read_text().replace("gain_position = 2.0",
                                                            "gain_position = 10.0")
    (tmp_path / "s.toml").write_text(text)
    p = freefloat("run", str(tmp_path / "s.toml"), "--quiet", "--duration", "0.5", "--out",
                  str(tmp_path / "run"))
    warn = [ln for ln in p.stderr.splitlines() if ln.startswith("freefloat: warning:")]
    assert len(warn) == 1, p.stderr
    assert ("gain_position = 10 1/s (8.58x) is above 4x the slowest servo mode (1.16 1/s"
            in warn[0]), warn
    assert "(damping ratio 0.171, below 0.25)" in warn[0], warn
    assert "Fix: set gain_position <= 4.66 1/s" in warn[0], warn
    assert "import-urdf --bandwidth 2.5 or more" in warn[0], warn


def test_published_numbers_with_balanceinertia_are_refused_naming_the_option(tmp_path, freefloat):
    """The issue's case: MuJoCo's own refusal suggests balanceinertia; with it MuJoCo silently
    balances link_5 while Pinocchio keeps the published tensor. The loader refuses it."""
    text = (FIX / "ets_vii.xml").read_text()
    old = '<compiler angle="radian" autolimits="true" inertiafromgeom="false"/>'
    assert old in text
    text = text.replace(old, old[:-2] + ' balanceinertia="true"/>')
    text = text.replace('fullinertia="0.57 0.599 0.2 0.0 -0.231 0.0"',
                        'fullinertia="0.57 0.599 0.129 0.0 -0.231 0.0"')
    (tmp_path / "ets_vii.xml").write_text(text)
    shutil.copy(FIX / "ets-vii-line.toml", tmp_path / "s.toml")
    p = freefloat("run", str(tmp_path / "s.toml"), "--quiet", "--out", str(tmp_path / "run"))
    assert p.returncode == 2, p.stderr
    line = text[:text.index('mass="26.2"')].count("\n") + 1
    assert (f"ets_vii.xml: body 'link_5' <inertial> (line {line}): MuJoCo and Pinocchio "
            "disagree on its inertia: MuJoCo [" in p.stderr), p.stderr
    assert "Pinocchio [0.57 0 -0.231; 0 0.599 0; -0.231 0 0.129]" in p.stderr, p.stderr
    line_c = text[:text.index("<compiler")].count("\n") + 1
    assert f'<compiler balanceinertia="true"> (line {line_c})' in p.stderr
    assert "Without it MuJoCo refuses the file: Error: inertia must satisfy A + B >= C" in p.stderr
    assert not (tmp_path / "run").exists()
