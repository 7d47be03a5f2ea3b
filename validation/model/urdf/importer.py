"""``freefloat import-urdf``: a URDF, unmodified, -> an MJCF file the harness accepts.

The MJCF is written here, not by MuJoCo's URDF importer (which drops visuals once geoms are
made non-colliding, rounds frames to 6 digits and refuses massless links): every number the
URDF gives reaches the file at full precision (``repr``, 17 significant digits), and the file
is proven against the URDF itself by an independent reader (validation/model/urdf/proof.py).

What the written file contains:

- one body per rigid group of links (validation/model/urdf/tree.py: fixed joints merged, mass
  properties composed exactly); the root on a free joint; gravity 0; RK4;
- a site per link at its frame (every link usable as a hand site), and ``ee`` at ``--ee-link``
  (+ offset, link frame);
- the links' visuals as visual-only geoms (validation/model/urdf/geometry.py);
- per moving joint a ``<velocity>`` servo (validation/model/urdf/servos.py; ``ctrlrange`` from
  the URDF's velocity limit) and a ``<motor>`` (gear 1, ``ctrlrange`` from its effort limit);
- joint damping, friction and armature are not written (none is in the momentum model);
- keyframe ``home``: each joint at 0, or, when 0 is outside or within 5 % of its range's ends,
  5 % of the range inside the nearer end.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from freefloat.controller.conventions import matrix_to_quat_wxyz
from freefloat.validation.errors import ModelError
from freefloat.validation.model.urdf import geometry
from freefloat.validation.model.urdf.reader import Joint, read_urdf
from freefloat.validation.model.urdf.servos import DEFAULT_BANDWIDTH, ServoSizing, size_servos
from freefloat.validation.model.urdf.tree import Tree, build_tree

HOME_MARGIN = 0.05  # of a joint's range: home keeps off the limits


def fmt(*values: float) -> str:
    """Numbers at full precision (round trip exact), ``-0`` written as ``0``."""
    return " ".join(repr(float(v) + 0.0) for v in np.ravel(values))


@dataclass
class ImportReport:
    """What the import did: the written file, the moving joints, the geoms kept, the servo
    sizing, and the notes (each decision and fallback)."""

    out: Path
    joints: list[str]
    n_bodies: int
    n_geoms: int
    n_meshes: int
    servos: ServoSizing
    notes: list[str] = field(default_factory=list)
    tree: Tree | None = None


def _home_value(j: Joint) -> float:
    if j.lower is None or j.upper is None:
        return 0.0
    span = j.upper - j.lower
    lo, hi = j.lower + HOME_MARGIN * span, j.upper - HOME_MARGIN * span
    return float(np.clip(0.0, lo, hi))


def _pose_attrs(T: np.ndarray) -> str:
    q = matrix_to_quat_wxyz(T[:3, :3])
    q = q if q[0] >= 0 else -q
    out = f'pos="{fmt(*T[:3, 3])}"'
    if not np.allclose(T[:3, :3], np.eye(3), rtol=0, atol=0):
        out += f' quat="{fmt(*q)}"'
    return out


def _write(tree: Tree, out: Path, ee_link: str, ee_offset: np.ndarray,
           package_paths: list[Path], kv: np.ndarray | None, timestep: float,
           header: str) -> tuple[str, int, int, list[str]]:
    """The MJCF text; (text, geoms, meshes, notes)."""
    u = tree.urdf
    notes: list[str] = []
    assets: list[str] = []
    mesh_ids: dict[tuple[str, tuple], str] = {}
    n_geoms = 0
    children: dict[str | None, list] = {}
    for b in tree.bodies:
        children.setdefault(b.parent, []).append(b)

    def body_xml(b, ind: str) -> list[str]:
        nonlocal n_geoms
        lines = []
        pose = "" if b.parent is None else " " + _pose_attrs(b.T_parent_body)
        lines.append(f'{ind}<body name="{b.name}"{pose}>')
        if b.joint is None:
            lines.append(f'{ind}  <freejoint name="{b.name}_free"/>')
        else:
            j = b.joint
            kind = "slide" if j.type == "prismatic" else "hinge"
            rng = "" if j.lower is None or j.upper is None else \
                f' range="{fmt(j.lower, j.upper)}"'
            lines.append(f'{ind}  <!-- joint \'{j.name}\' ({j.type}, URDF line {j.line}) -->')
            lines.append(f'{ind}  <joint name="{j.name}" type="{kind}" axis="{fmt(*j.axis)}"'
                         f'{rng}/>')
        mp = tree.mass_props(b)
        full = [mp.I_com[0, 0], mp.I_com[1, 1], mp.I_com[2, 2], mp.I_com[0, 1],
                mp.I_com[0, 2], mp.I_com[1, 2]]
        merged = [ln for ln in b.links if ln != b.name]
        if merged:
            lines.append(f"{ind}  <!-- links {', '.join(merged)} merged (fixed joints): mass "
                         "properties composed exactly -->")
        lines.append(f'{ind}  <inertial pos="{fmt(*mp.com)}" mass="{fmt(mp.mass)}" '
                     f'fullinertia="{fmt(*full)}"/>')
        for ln, T_body_link in b.links.items():
            link = u.links[ln]
            gs, gnotes = geometry.drawn(link, u.path, package_paths)
            notes.extend(gnotes)
            for k, g in enumerate(gs):
                T = T_body_link @ g.T_link_geom
                attrs = f'name="{ln}_geom{k}" {_pose_attrs(T)} rgba="{fmt(*g.rgba)}"'
                if g.kind == "mesh":
                    key = (str(g.mesh), g.scale)
                    if key not in mesh_ids:
                        mesh_ids[key] = f"mesh{len(mesh_ids)}_{g.mesh.stem}"
                        rel = os.path.relpath(g.mesh.resolve(), out.parent.resolve())
                        assets.append(f'    <mesh name="{mesh_ids[key]}" file="{rel}" '
                                      f'scale="{fmt(*g.scale)}"/>')
                    lines.append(f'{ind}  <geom {attrs} type="mesh" mesh="{mesh_ids[key]}"/>')
                else:
                    lines.append(f'{ind}  <geom {attrs} type="{g.kind}" size="{fmt(*g.size)}"/>')
                n_geoms += 1
            if ln != "ee":
                lines.append(f'{ind}  <site name="{ln}" {_pose_attrs(T_body_link)}/>')
            else:
                notes.append("link 'ee': its frame site is not written (the name is the hand "
                             "site's)")
            if ln == ee_link:
                T = T_body_link.copy()
                T[:3, 3] = T_body_link[:3, :3] @ ee_offset + T_body_link[:3, 3]
                lines.append(f'{ind}  <site name="ee" {_pose_attrs(T)} group="2" '
                             'size="0.01"/>')
        for c in children.get(b.name, []):
            lines += body_xml(c, ind + "  ")
        lines.append(f"{ind}</body>")
        return lines

    body = body_xml(tree.bodies[0], "    ")
    act: list[str] = []
    if kv is not None:
        for j, k in zip(tree.moving, kv, strict=True):
            cr = "" if j.velocity is None else \
                f' ctrllimited="true" ctrlrange="{fmt(-j.velocity, j.velocity)}"'
            act.append(f'    <velocity name="{j.name}_vel" joint="{j.name}" kv="{fmt(k)}"{cr}/>')
        for j in tree.moving:
            cr = "" if j.effort is None else \
                f' ctrllimited="true" ctrlrange="{fmt(-j.effort, j.effort)}"'
            act.append(f'    <motor name="{j.name}_motor" joint="{j.name}" gear="1"{cr}/>')
    home = [_home_value(j) for j in tree.moving]
    key = ""
    if kv is not None:
        qpos = fmt(0, 0, 0, 1, 0, 0, 0, *home)
        key = (f'  <keyframe>\n    <key name="home" qpos="{qpos}" '
               f'ctrl="{fmt(*([0.0] * 2 * len(home)))}"/>\n  </keyframe>\n')
    text = (header + f'<mujoco model="{u.name}">\n'
            '  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>\n'
            f'  <option timestep="{fmt(timestep)}" integrator="RK4" gravity="0 0 0"/>\n'
            '  <default>\n    <geom contype="0" conaffinity="0" group="2"/>\n'
            '    <site size="0.005" group="5"/>\n  </default>\n'
            + (("  <asset>\n" + "\n".join(assets) + "\n  </asset>\n") if assets else "")
            + "  <worldbody>\n" + "\n".join(body) + "\n  </worldbody>\n"
            + (("  <actuator>\n" + "\n".join(act) + "\n  </actuator>\n") if act else "")
            + key + "</mujoco>\n")
    return text, n_geoms, len(mesh_ids), notes


def _compile(text: str, out: Path, u_path: Path) -> mujoco.MjModel:
    tmp = out.with_name(f".{out.name}.{os.getpid()}.compile.xml")
    try:
        tmp.write_text(text)
        return mujoco.MjModel.from_xml_path(str(tmp))
    except ValueError as exc:
        msg = " ".join(str(exc).split())
        raise ModelError(str(u_path), "", f"MuJoCo refuses the written model: {msg}.",
                         "report this URDF to the freefloat developers (the importer should "
                         "have refused it by name).") from exc
    finally:
        tmp.unlink(missing_ok=True)


def import_urdf(urdf: str | Path, out: str | Path, ee_link: str,
                ee_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
                package_paths: list[str | Path] | None = None,
                weld: dict[str, float | None] | None = None,
                bandwidth: float = DEFAULT_BANDWIDTH) -> ImportReport:
    """Write the contract MJCF of ``urdf`` to ``out``. Raises ModelError (file, line, link).

    Args:
        ee_link: the link that carries the hand site ``ee``; ``ee_offset`` [m] in its frame.
        package_paths: directories that hold ``package://`` packages.
        weld: joints to weld -> value [rad or m] (None: 0 clipped into its range).
        bandwidth: the slowest servo mode wanted [1/s] (servos.py).
    """
    urdf, out = Path(urdf), Path(out)
    u = read_urdf(urdf)
    if ee_link not in u.links:
        raise ModelError(str(urdf), f"link '{ee_link}'", "does not exist; links: "
                         f"{', '.join(u.links)}.", "name an existing link with --ee-link.")
    if not (bandwidth > 0 and np.isfinite(bandwidth)):
        raise ModelError(str(urdf), "--bandwidth", f"{bandwidth!r} 1/s is not a positive "
                         "rate.", "give the slowest servo mode wanted, e.g. 10.")
    tree = build_tree(u, weld)
    if not tree.moving:
        raise ModelError(str(urdf), "", "the URDF has no revolute, continuous or prismatic "
                         "joint left to move.", "give the arm at least one moving joint.")
    pkgs = [Path(p) for p in (package_paths or [])]
    for p in pkgs:
        if not p.is_dir():
            raise ModelError(str(p), "--package-path", "is not a directory.",
                             "give the directory that holds the URDF's packages.")
    ee = np.asarray(ee_offset, dtype=float)
    out.parent.mkdir(parents=True, exist_ok=True)
    # pass 1: no actuators, to size the servos on the compiled inertia
    text, _, _, _ = _write(tree, out, ee_link, ee, pkgs, None, 1e-3, "")
    m = _compile(text, out, urdf)
    dofs = np.array([m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j.name)]
                     for j in tree.moving])
    home = m.qpos0.copy()
    for j in tree.moving:
        home[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j.name)]] = \
            _home_value(j)
    sz = size_servos(m, dofs, home, bandwidth)
    notes = list(tree.notes)
    for j in tree.moving:
        if j.effort is None:
            notes.append(f"joint '{j.name}': no effort limit, its motor is unlimited")
    header = _header(u.path.name, tree, ee_link, ee, sz)
    text, n_geoms, n_meshes, gnotes = _write(tree, out, ee_link, ee, pkgs, sz.kv, sz.timestep,
                                             header)
    notes += gnotes
    _compile(text, out, urdf)
    out.write_text(text)
    return ImportReport(out, [j.name for j in tree.moving], len(tree.bodies), n_geoms, n_meshes,
                        sz, notes, tree)


def _header(name: str, tree: Tree, ee_link: str, ee: np.ndarray, sz: ServoSizing) -> str:
    rule = "\n".join(
        f"    {j.name}: kv = {k:.6g} (effective inertia {i:.6g})"
        + (f", servo ctrlrange +-{j.velocity:g} from the URDF velocity limit" if j.velocity
           else "") + (f", motor +-{j.effort:g} from its effort limit" if j.effort else "")
        for j, k, i in zip(tree.moving, sz.kv, sz.I_eff, strict=True))
    welded = "".join(f"\n  Welded: {j} at {v!r}." for j, v in tree.welded.items())
    return (f"<!--\n  Written by freefloat import-urdf from {name} (unmodified); every number "
            "at full precision.\n"
            f"  Base: link '{tree.bodies[0].name}' on a free joint; gravity 0; RK4, dt = "
            f"{sz.timestep:g} s (lambda_max dt <= 0.05);\n  geoms visual only (no contacts); "
            "joint damping, friction and armature not written (not in the\n  momentum model); "
            "fixed joints merged, mass properties composed exactly; a site per link.\n"
            f"  Site 'ee' on link '{ee_link}' at {fmt(*ee)} m (link frame).{welded}\n"
            "  Servo gains (rule): kv_j = c I_j, I_j = min over "
            "64 configurations (home + random in the ranges)\n  of the effective inertia "
            "1 / (M^-1)_jj of the free-floating joint-space inertia M (mj_fullM), one factor "
            f"c\n  for all joints such that the slowest mode of M^-1 D is {sz.bandwidth:g} 1/s "
            f"(--bandwidth). Modes: {sz.lambda_min:.4g}-{sz.lambda_max:.4g} 1/s\n  (time "
            f"constants {1e3 / sz.lambda_max:.3g}-{1e3 / sz.lambda_min:.3g} ms).\n{rule}\n"
            "  Keyframe 'home': joints at 0 (5 % of the range inside a limit when 0 is not).\n"
            "-->\n")
