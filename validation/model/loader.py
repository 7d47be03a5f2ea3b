"""One loader, two engines: an MJCF file -> MuJoCo model + Pinocchio robot + their mapping.

:func:`load_model` compiles the file in MuJoCo, applies every refusal
(:mod:`freefloat.validation.model.refusals`: what the harness's analytic model does not cover,
named with the file, the element and the fix), builds the Pinocchio side, proves both engines
read the same mass properties and joints (``validation/model/identity.py``) and maps the joints
of one onto the other. Joints whose MJCF default class is :data:`ELASTIC_CLASS` are the passive
spring hinges of flexible links: the controller never sees them, the predictions and checks use
them all.
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass
from dataclasses import field as dc_field
from pathlib import Path

import mujoco
import numpy as np

from freefloat.controller.robot import FreeFloatingRobot
from freefloat.validation.errors import ModelError
from freefloat.validation.model import identity
from freefloat.validation.model.refusals import (
    ELASTIC_CLASS as ELASTIC_CLASS,  # the user-facing name of the class, importable from here
)
from freefloat.validation.model.refusals import (
    _check_contacts,
    _check_finite,
    _check_gravity,
    _check_inertia,
    _check_joint_names,
    _check_joint_order,
    _check_site,
    _check_tree,
    _elastic_joints,
    _mujoco_element,
    _name,
    _refuse_difference,
    actuator_kind,
    check_actuator_types,
)

# Per-process cache of loaded models, None = off. A campaign worker switches it on
# (validation/studies/campaign/worker.py) so that each distinct model file (by resolved path and the
# sha256 of its bytes) is compiled and cross-checked once per process; every hit gets its own
# copy of the MjModel, which a run mutates (timestep, integrator, idle actuators).
MODEL_CACHE: dict | None = None


@dataclass(frozen=True)
class LoadedModel:
    """The same MJCF file in both engines, and the mapping between them.

    Attributes:
        path: the model file.
        sha256: hex digest of the file's bytes.
        mj: MuJoCo model (``opt.gravity`` zero).
        robot: the Pinocchio side (:class:`controller.robot.FreeFloatingRobot`).
        joint_names: hinge/slide joints in MuJoCo order (= controller order).
        mj_qpos_adr / mj_dof_adr: (n,) MuJoCo qpos / qvel address of each joint.
        pin_idx_q / pin_idx_v: (n,) Pinocchio q / v index of each joint (same joint order).
        ee_site: end-effector site name; ``mj_ee_site_id`` its MuJoCo id,
            ``robot.ee_frame_id`` its Pinocchio frame.
        actuator_of_joint: (n,) MuJoCo actuator id driving each joint, or -1.
        contacts_allowed: the caller opted in to contacts (momentum is then not conserved).
        identity: the cross-engine comparison (validation/model/identity.py): for every body group
            and joint, the relative gap of each quantity between MuJoCo and Pinocchio.
    """

    path: Path
    sha256: str
    mj: mujoco.MjModel
    robot: FreeFloatingRobot
    joint_names: tuple[str, ...]
    mj_qpos_adr: np.ndarray
    mj_dof_adr: np.ndarray
    pin_idx_q: np.ndarray
    pin_idx_v: np.ndarray
    ee_site: str
    mj_ee_site_id: int
    actuator_of_joint: np.ndarray
    contacts_allowed: bool = False
    identity: dict = dc_field(default_factory=dict)  # {element: {quantity: rel gap}} across engines
    # (n,) True for the passive spring joints of class "elastic" (flexible links); empty: none
    elastic: np.ndarray = dc_field(default_factory=lambda: np.zeros(0, dtype=bool))

    @property
    def n(self) -> int:
        """Number of hinge/slide joints."""
        return len(self.joint_names)

    @property
    def actuated(self) -> np.ndarray:
        """(n_a,) indices (into the joints) of the joints the controller drives: all but the
        elastic ones, in model order (the controller's joint order)."""
        if not self.elastic.any():
            return np.arange(self.n)
        return np.flatnonzero(~self.elastic)

    @property
    def actuated_names(self) -> tuple[str, ...]:
        """Names of :attr:`actuated`."""
        return tuple(self.joint_names[j] for j in self.actuated)


def _compile(path: Path) -> tuple[mujoco.MjModel, str]:
    if not path.is_file():
        what = "is a directory, not a model file" if path.is_dir() else "model file not found"
        raise ModelError(str(path), "", f"{what}.",
                         "pass an existing .xml path or a shipped model name (see models/).")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ModelError(str(path), "", f"cannot read the file: {exc.strerror}.") from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ModelError(str(path), "", f"not a UTF-8 text file ({exc.reason} at byte "
                         f"{exc.start}).", "pass an MJCF .xml file.") from exc
    try:
        m = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:  # MuJoCo's XML/compile error, which names element and line
        msg = " ".join(str(exc).split())
        raise ModelError(str(path), _mujoco_element(msg, text), f"MuJoCo rejects the model: {msg}",
                         "correct the element named in MuJoCo's message.") from exc
    return m, text


def _actuators(m: mujoco.MjModel, joint_ids: list[int]) -> np.ndarray:
    """(n,) the velocity servo of each joint (the actuator the harness commands), or -1."""
    act = np.full(len(joint_ids), -1, dtype=int)
    for a in range(m.nu):
        if (m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                and actuator_kind(m, a) == "velocity"):
            j = int(m.actuator_trnid[a, 0])
            if j in joint_ids and act[joint_ids.index(j)] < 0:
                act[joint_ids.index(j)] = a
    return act


def load_model(path: str | Path, ee_site: str = "ee", allow_contacts: bool = False
               ) -> LoadedModel:
    """Load one MJCF file into MuJoCo and Pinocchio, validate it and map the two.

    Args:
        path: MJCF file.
        ee_site: name of the end-effector ``<site>``.
        allow_contacts: accept geoms that can collide (the caller must then not check momentum).

    Raises:
        ModelError: for anything the harness cannot model (see the module docstring).
    """
    path = Path(path)
    if MODEL_CACHE is not None:
        import copy

        ck = (str(path.resolve()), hashlib.sha256(path.read_bytes()).hexdigest(), ee_site,
              allow_contacts)
        if ck not in MODEL_CACHE:
            MODEL_CACHE[ck] = _load_model(path, ee_site, allow_contacts)
        hit = MODEL_CACHE[ck]
        return dataclasses.replace(hit, mj=copy.copy(hit.mj))
    return _load_model(path, ee_site, allow_contacts)


def _load_model(path: Path, ee_site: str, allow_contacts: bool) -> LoadedModel:
    m, text = _compile(path)
    sp = str(path)
    _check_finite(m, sp, text)
    _check_tree(m, sp, text)
    _check_gravity(m, sp, text)
    if not allow_contacts:
        _check_contacts(m, sp, text)
    _check_inertia(m, sp, text)
    check_actuator_types(m, sp, text)
    sid = _check_site(m, sp, ee_site)
    robot = FreeFloatingRobot.from_mjcf(path, ee_site, check_inertia=False)
    joint_ids = list(range(1, m.njnt))
    names = tuple(_name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joint_ids)
    pm = robot.model
    _check_joint_names(m, pm, sp, names)
    pin_ids = [pm.getJointId(nm) for nm in names]
    pin_idx_q = np.array([pm.joints[i].idx_q for i in pin_ids])
    pin_idx_v = np.array([pm.joints[i].idx_v for i in pin_ids])
    _check_joint_order(m, pm, sp, names, pin_idx_q, pin_idx_v)
    diffs = identity.compare(m, pm)
    bad = identity.worst(diffs)
    if bad is not None:
        _refuse_difference(sp, text, bad, identity.culprit(path, bad, pm))
    return LoadedModel(
        path=path.resolve(),
        sha256=hashlib.sha256(path.read_bytes()).hexdigest(),
        mj=m,
        robot=robot,
        joint_names=names,
        mj_qpos_adr=np.array([m.jnt_qposadr[j] for j in joint_ids]),
        mj_dof_adr=np.array([m.jnt_dofadr[j] for j in joint_ids]),
        pin_idx_q=pin_idx_q,
        pin_idx_v=pin_idx_v,
        ee_site=ee_site,
        mj_ee_site_id=int(sid),
        actuator_of_joint=_actuators(m, joint_ids),
        contacts_allowed=allow_contacts,
        identity=identity.figures(diffs),
        elastic=_elastic_joints(m, path, text),
    )
