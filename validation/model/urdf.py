"""``freefloat import-urdf``: a URDF -> an MJCF file the harness accepts.

MuJoCo compiles the URDF itself (``mujoco.MjSpec.from_file``); the spec is then edited into the
contract and saved, and the written file is loaded back through the loader, so the cross-engine
identities (validation/model/identity.py) are proven on the file as written:

- a free joint on the root link (the free-floating base); gravity 0; RK4 at 1 ms;
- every geom visual only (``contype = conaffinity = 0``, group 2): no contacts;
- joint damping, friction, armature and actuator force ranges removed (none is in the momentum
  model); the URDF's velocity limits become the servos' ``ctrlrange`` (saturation is recorded);
- the mass properties written at full precision from the URDF's ``<inertial>`` (MuJoCo's XML
  writer rounds to 6 digits): ``pos``, ``mass`` and ``fullinertia`` in the link frame;
- one ``<velocity>`` servo per moving joint, gains from the joint-space inertia (:func:`gains`,
  the rule is written into the file);
- an ``ee`` site at the link the user names (at an offset in that link's frame);
- a keyframe ``home`` at zero joints (clipped into the ranges).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from freefloat.validation.errors import ModelError

LAMBDA_DT = 0.05  # the shipped files' rule: fastest servo mode lambda_max dt <= 0.05 (RK4)
TIMESTEP = 1e-3  # [s]
N_CONFIGS = 64  # joint configurations the gains are sized over (the zero pose + random ones)


def _rpy(rpy: list[float]) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _inertials(urdf: Path) -> dict[str, tuple[np.ndarray, float, np.ndarray]]:
    """link -> (CoM [m], mass [kg], inertia about the CoM in link axes [kg m^2]) as written."""
    out = {}
    for link in ET.parse(urdf).getroot().iter("link"):
        ine = link.find("inertial")
        if ine is None:
            continue
        org = ine.find("origin")
        xyz = [float(v) for v in (org.get("xyz", "0 0 0") if org is not None else "0 0 0").split()]
        rpy = [float(v) for v in (org.get("rpy", "0 0 0") if org is not None else "0 0 0").split()]
        i = ine.find("inertia")
        g = {k: float(i.get(k, 0)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        T = np.array([[g["ixx"], g["ixy"], g["ixz"]], [g["ixy"], g["iyy"], g["iyz"]],
                      [g["ixz"], g["iyz"], g["izz"]]])
        R = _rpy(rpy)
        out[link.get("name")] = (np.array(xyz), float(ine.find("mass").get("value")), R @ T @ R.T)
    return out


def _velocity_limits(urdf: Path) -> dict[str, float]:
    out = {}
    for j in ET.parse(urdf).getroot().iter("joint"):
        lim = j.find("limit")
        if lim is not None and lim.get("velocity") and float(lim.get("velocity")) > 0:
            out[j.get("name")] = float(lim.get("velocity"))
    return out


def gains(m: mujoco.MjModel, dofs: np.ndarray, rng_seed: int = 0
          ) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Servo gains kv [N m s/rad] for the joints at ``dofs``: kv_j = c * I_j, I_j the smallest
    effective inertia ``1 / (M^-1)_jj`` over the configurations, c one factor for all joints
    such that the fastest mode of ``M^-1 D`` over the configurations has ``lambda dt`` =
    :data:`LAMBDA_DT`. Returns (kv, I_eff_min, lambda_min, lambda_max) over the configurations.
    """
    d = mujoco.MjData(m)
    rng = np.random.default_rng(rng_seed)
    jnt = [int(np.nonzero(m.jnt_dofadr == v)[0][0]) for v in dofs]
    configs = []
    for k in range(N_CONFIGS):
        q = m.qpos0.copy()
        for j in jnt:
            lo, hi = m.jnt_range[j] if m.jnt_limited[j] else (-np.pi, np.pi)
            q[m.jnt_qposadr[j]] = 0.0 if k == 0 else rng.uniform(lo, hi)
        configs.append(q)
    M = np.zeros((m.nv, m.nv))
    Minvs = []
    for q in configs:
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        Minvs.append(np.linalg.inv(M)[np.ix_(dofs, dofs)])
    I_eff = np.min([1.0 / np.diag(Mi) for Mi in Minvs], axis=0)

    def lams(kv: np.ndarray) -> np.ndarray:
        s = np.sqrt(kv)
        return np.array([np.linalg.eigvalsh(s[:, None] * Mi * s[None, :]) for Mi in Minvs])

    c = LAMBDA_DT / (TIMESTEP * lams(I_eff).max())  # eigenvalues scale linearly with c
    kv = c * I_eff
    lam = lams(kv)
    return kv, I_eff, float(lam.min()), float(lam.max())


def import_urdf(urdf: str | Path, out: str | Path, ee_link: str,
                ee_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Path:
    """Write the contract MJCF of ``urdf`` to ``out``; returns ``out``. Raises ModelError."""
    urdf, out = Path(urdf), Path(out)
    if not urdf.is_file():
        raise ModelError(str(urdf), "", "URDF file not found.", "pass an existing .urdf path.")
    try:
        spec = mujoco.MjSpec.from_file(str(urdf))
    except ValueError as exc:
        raise ModelError(str(urdf), "", f"MuJoCo cannot read the URDF: "
                         f"{' '.join(str(exc).split())}", "correct the element named.") from exc
    spec.compiler.fusestatic = False  # keep every link (the ee link may hang on a fixed joint)
    root = spec.worldbody.first_body()
    if root is None:
        raise ModelError(str(urdf), "", "the URDF has no links.", "add a root link.")
    links = {b.name: b for b in spec.bodies}
    if ee_link not in links:
        raise ModelError(str(urdf), f"link '{ee_link}'", "does not exist; links: "
                         f"{', '.join(n for n in links if n != 'world')}.",
                         "name an existing link with --ee-link.")
    inertials = _inertials(urdf)
    missing = [n for n in links if n not in ("world",) and n not in inertials]
    if missing:
        raise ModelError(str(urdf), f"link '{missing[0]}'", "has no <inertial>: a body "
                         "without mass properties cannot be simulated or predicted.",
                         "give every link an <inertial> with origin, mass and inertia.")
    root.add_freejoint(name=f"{root.name}_free")
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    spec.option.timestep = TIMESTEP
    spec.compiler.autolimits = True
    for g in spec.geoms:
        g.contype, g.conaffinity, g.group = 0, 0, 2
    moving = [j for j in spec.joints if j.type in (mujoco.mjtJoint.mjJNT_HINGE,
                                                     mujoco.mjtJoint.mjJNT_SLIDE)]
    for j in spec.joints:
        j.damping, j.frictionloss, j.armature = [0.0, 0.0, 0.0], 0.0, 0.0
        j.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
    if not moving:
        raise ModelError(str(urdf), "", "the URDF has no revolute or prismatic joint.",
                         "give the arm at least one moving joint.")
    site = links[ee_link].add_site(name="ee", pos=list(ee_offset))
    site.size = [0.02, 0.02, 0.02]
    m = _compile(spec, urdf, inertials)
    dofs = np.array([m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j.name)]
                     for j in moving])
    kv, I_eff, lam_lo, lam_hi = gains(m, dofs)
    vlim = _velocity_limits(urdf)
    for j, k in zip(moving, kv, strict=True):
        a = spec.add_actuator(name=f"{j.name}_vel", target=j.name,
                              trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.set_to_velocity(kv=float(k))
        if j.name in vlim:
            a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            a.ctrlrange = [-vlim[j.name], vlim[j.name]]
    m = _compile(spec, urdf, inertials)
    home = np.zeros(len(moving))
    for i, j in enumerate(moving):
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j.name)
        if m.jnt_limited[jid]:
            home[i] = np.clip(0.0, *m.jnt_range[jid])
    qpos = m.qpos0.copy()
    for i, j in enumerate(moving):
        qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j.name)]] = home[i]
    spec.add_key(name="home", qpos=qpos.tolist(), ctrl=[0.0] * m.nu)
    xml = spec.to_xml()
    xml = _exact_inertials(xml, inertials)
    rule = "\n".join(
        f"    {j.name}: kv = {k:.6g} N m s/rad (effective inertia {i:.6g} kg m^2"
        + (f", ctrlrange +-{vlim[j.name]:g} rad/s from the URDF velocity limit)" if j.name in
           vlim else ")") for j, k, i in zip(moving, kv, I_eff, strict=True))
    header = (f"<!--\n  Written by freefloat import-urdf from {urdf.name}.\n"
              f"  Base: link '{root.name}' on a free joint; gravity 0; RK4, dt = {TIMESTEP:g} s; "
              "every geom visual only (no contacts);\n  joint damping, friction, armature and "
              "force ranges removed (not in the momentum model); mass properties\n  as written "
              "in the URDF (pos, mass, fullinertia in the link frame, full precision).\n"
              f"  Site 'ee' on link '{ee_link}' at {list(ee_offset)} m (link frame).\n"
              "  Servo gains (rule): kv_j = c I_j, I_j = min over "
              f"{N_CONFIGS} configurations (zero pose + random in the ranges)\n  of the "
              "effective inertia 1 / (M^-1)_jj of the free-floating joint-space inertia M "
              "(mj_fullM), one factor c\n  for all joints such that the fastest mode of "
              f"M^-1 D (D = diag(0, ..., kv)) has lambda_max dt = {LAMBDA_DT:g} over\n  those "
              f"configurations (>= {1 / LAMBDA_DT:.0f} steps per servo time constant: RK4 is "
              f"explicit). Modes: {lam_lo:.4g}-{lam_hi:.4g} 1/s\n  (time constants "
              f"{1e3 / lam_hi:.3g}-{1e3 / lam_lo:.3g} ms).\n{rule}\n"
              "  Keyframe 'home': zero joints (clipped into the ranges).\n-->\n")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(header + xml)
    return out


def _compile(spec: mujoco.MjSpec, urdf: Path, inertials: dict) -> mujoco.MjModel:
    """spec.compile(), MuJoCo's refusal as a ModelError naming the URDF link and the fix."""
    try:
        return spec.compile()
    except ValueError as exc:
        msg = " ".join(str(exc).split())
        hit = re.search(r"Element name '([^']*)'", msg)
        link = hit.group(1) if hit else ""
        problem = f"MuJoCo refuses the robot: {msg}."
        fix = "correct the element named."
        if "A + B >= C" in msg and link in inertials:
            lam = np.sort(np.linalg.eigvalsh(inertials[link][2]))
            problem = (f"its <inertia> has principal moments {lam[0]:.4g}, {lam[1]:.4g}, "
                       f"{lam[2]:.4g} kg m^2: {lam[0]:.4g} + {lam[1]:.4g} < {lam[2]:.4g} "
                       "violates A + B >= C, no rigid body has it (MuJoCo refuses it).")
            fix = ("correct the link's <inertia> to a physical tensor and say so in the file; "
                   "not balanceinertia, which changes MuJoCo's copy only (Pinocchio would "
                   "read the raw tensor and the loader refuses the difference).")
        raise ModelError(str(urdf), f"link '{link}'" if link else "", problem, fix) from exc


def _exact_inertials(xml: str, inertials: dict) -> str:
    """Replace each body's first ``<inertial .../>`` by the URDF's exact values."""
    def fmt(a) -> str:
        return " ".join(repr(float(x)) for x in np.ravel(a))

    for name, (pos, mass, tensor) in inertials.items():
        pat = re.compile(rf'(<body name="{re.escape(name)}"[^>]*>\s*)<inertial [^>]*/>')
        full = [tensor[0, 0], tensor[1, 1], tensor[2, 2], tensor[0, 1], tensor[0, 2], tensor[1, 2]]
        xml = pat.sub(lambda mt, p=pos, ms=mass, f=full: mt.group(1) +
                      f'<inertial pos="{fmt(p)}" mass="{ms!r}" fullinertia="{fmt(f)}"/>',
                      xml, count=1)
    return xml
