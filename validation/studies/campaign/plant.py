"""Model editing for campaigns (MuJoCo's ``MjSpec``) and the controller's model under mismatch.

:func:`write_dispersed_model` reads the nominal MJCF with ``mujoco.MjSpec.from_file``, sets each
dispersed body's ``mass``, ``ipos`` (CoM [m], body frame) and inertia (``inertia`` = principal
moments [kg m^2], ``iquat`` = principal axes, scalar-first) and writes ``spec.to_xml()`` next to
the run: the run is reproducible from its own files. MuJoCo compiles the spec while writing,
so a body its compiler refuses is refused here too (as :class:`NonPhysicalSample`).

:func:`controller_model` is the run side (called by ``prepare`` for a scenario with a
``controller_model`` key): the controller's :class:`FreeFloatingRobot` from that file, while
the plant, the predictions and the checks keep the scenario's ``model``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from freefloat.validation.errors import ScenarioError
from freefloat.validation.studies.campaign.inertia import physical_problem, principal


class NonPhysicalSample(ValueError):
    """A dispersed body that is not a rigid body (names the body and why)."""


def body_inertia(spec: mujoco.MjSpec, name: str) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass [kg], CoM in the body frame [m], inertia tensor about the CoM, body frame
    [kg m^2]) of body ``name`` as the spec declares it (``<inertial>`` with diaginertia and an
    optional quat, or fullinertia)."""
    b = spec.body(name)
    if b is None:
        names = [x.name for x in spec.bodies if x.name and x.name != "world"]
        raise KeyError(f"no body {name!r}; bodies: {', '.join(names)}")
    if np.isfinite(b.fullinertia[0]):
        xx, yy, zz, xy, xz, yz = b.fullinertia
        I_body = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    else:
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, np.asarray(b.iquat, dtype=float) / np.linalg.norm(b.iquat))
        R = R.reshape(3, 3)
        I_body = R @ np.diag(b.inertia) @ R.T
    return float(b.mass), np.array(b.ipos, dtype=float), I_body


def set_body_inertia(spec: mujoco.MjSpec, name: str, mass: float, com: np.ndarray,
                     I_body: np.ndarray) -> None:
    """Write mass [kg], CoM [m] and tensor [kg m^2] (body frame) into body ``name``; refuse a
    non-physical one (:class:`NonPhysicalSample`) before MuJoCo sees it."""
    lam, R = principal(I_body)
    if (why := physical_problem(mass, lam)) is not None:
        raise NonPhysicalSample(f"body {name!r}: {why}")
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R.ravel())
    b = spec.body(name)
    b.mass = float(mass)
    b.ipos = np.asarray(com, dtype=float)
    b.fullinertia = [np.nan, 0, 0, 0, 0, 0]  # diaginertia + iquat, not both forms
    b.inertia = lam
    b.iquat = q
    b.explicitinertial = True


def write_dispersed_model(nominal: Path, out: Path, bodies: dict[str, dict[str, Any]],
                          header: str = "") -> Path:
    """The nominal MJCF with ``bodies`` (name -> {mass, com, inertia}) replaced, written to
    ``out`` (``header``: an XML comment saying what was dispersed)."""
    spec = mujoco.MjSpec.from_file(str(nominal))
    for name, p in bodies.items():
        set_body_inertia(spec, name, p["mass"], p["com"], p["inertia"])
    try:
        xml = spec.to_xml()
    except ValueError as exc:  # MuJoCo's compiler refused the edited spec
        raise NonPhysicalSample(f"MuJoCo refuses the dispersed model: {exc}") from exc
    xml = _full_precision(xml, spec, bodies)
    if header:
        xml = f"<!--\n{header.replace('--', '- -')}\n-->\n{xml}"
    out.write_text(xml, encoding="utf-8")
    return out


def _full_precision(xml: str, spec: mujoco.MjSpec, bodies: dict[str, Any]) -> str:
    """``to_xml`` prints 6 significant digits (a quaternion to ~1e-6, so a tensor to ~1e-5
    relative): the dispersed bodies' ``<inertial>`` attributes are rewritten with every digit
    (``repr``), so that the file holds the sampled values to the last bit."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(xml)
    for name in bodies:
        b = spec.body(name)
        el = root.find(f".//body[@name='{name}']/inertial")
        if el is None:
            raise NonPhysicalSample(f"body {name!r}: to_xml wrote no <inertial> for it")
        el.set("pos", " ".join(repr(float(x)) for x in b.ipos))
        el.set("quat", " ".join(repr(float(x)) for x in b.iquat))
        el.set("mass", repr(float(b.mass)))
        el.set("diaginertia", " ".join(repr(float(x)) for x in b.inertia))
    return ET.tostring(root, encoding="unicode") + "\n"


def controller_model(setup: Any) -> Any:
    """The controller's analytic model for a scenario with ``controller_model``: loaded by the
    same loader as the plant (both engines, refusals), and refused unless it has the plant's
    joints and end-effector site (the same robot, other mass properties)."""
    from freefloat.validation.model.loader import load_model

    s, lm = setup.scenario, setup.lm
    path = s.model_file("controller_model")
    sp = str(s.path or s.name)
    clm = load_model(path, s.ee_site)
    if clm.joint_names != lm.joint_names:
        raise ScenarioError(sp, s.where("controller_model"), f"{path} has joints "
                            f"{list(clm.joint_names)}, the plant {lm.path} has "
                            f"{list(lm.joint_names)}: model mismatch means the same robot with "
                            "other mass properties.", "give a model of the same robot.")
    setup.notes.append(f"model mismatch: the controller's analytic model is {clm.path} "
                       f"(sha256 {clm.sha256[:12]}), the plant is {lm.path}; predictions and "
                       "checks use the plant's.")
    if clm.elastic.any():  # a flexible estimate: the controller is still the quasi-rigid one
        from freefloat.validation.model import flexible

        return flexible.rigid_robot(clm)
    return clm.robot
