"""Writer of ``seed_3dof_flexible.xml``: the seed arm with links 2 and 3 as lumped beams.

The shipped XML is this module's output (``python -m freefloat.models.flexible_beam`` rewrites
it; ``tests/model/test_flexible.py`` checks that the file equals what this writes, and that every
link's composite mass, CoM and inertia at rest equal Table 1 to 1e-12). The numbers and their
sources are written into the file's comments.

Beam model (Hencky bar chain, the lumped Euler-Bernoulli beam): a link of length L is split into
N springs at x_i = (i - 1/2) L/N, i = 1..N, joining N + 1 rigid segments of lengths l/2, l, ...,
l, l/2 (l = L/N). Each spring is a passive hinge about the link's y axis (bending in the arm's
plane) with stiffness k = EI / l: a segment of length l of a beam under a bending moment M turns
by M l / EI, which is what the spring between two segment midpoints concentrates. The chain's
static tip deflection converges to the beam's at O(1/N^2); the dynamics (first natural
frequency) converge as the convergence study below shows.

Mass distribution (Table 1 cannot be a uniform rod: 60 kg over 3.5 m has m L^2/12 = 61.25 kg m^2
about the CoM, Table 1 says 14.4): a thin-walled aluminium tube of mass m_t, uniform along the
link, carrying a compact mass m_c at mid-length (the link's drive and electronics); m_t is what
makes the composite inertia exactly Table 1's (see :func:`link_mass_split`). Axial inertia
(0.35 kg m^2) is shared in proportion to mass.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

# Table 1 (shared/seed/README.md), links 2 and 3
LINK_MASS = 60.0  # [kg]
LINK_LENGTH = 3.5  # [m]
LINK_IXX = 0.35  # [kg m^2] about the CoM, axial
LINK_IYY = 14.4  # [kg m^2] about the CoM, transverse (= Izz)

# material and cross-section (chosen): aluminium 6061-T6 tube of outer radius 25 mm, its wall
# from the tube's mass. A slender boom: its first elastic mode is a few Hz, as on large space
# arms, and its fastest lumped mode stays inside RK4's stability at the seed's 1 ms step (a
# 0.1 m tube of the same mass would be 26x stiffer and need a ~6x smaller step)
E_ALUMINIUM = 68.9e9  # [Pa] Young's modulus of 6061-T6
RHO_ALUMINIUM = 2700.0  # [kg/m^3]
TUBE_RADIUS = 0.025  # [m] outer radius

# springs per flexible link: chosen by the convergence study on the first natural frequency
# (tests/model/test_flexible.py::test_spring_count_converges, table in models/README.md)
N_SPRINGS = 2

# stiffness-proportional (Rayleigh) structural damping: c = BETA k per spring, a material
# property (chosen): a mode whose strain energy is all in the springs gets zeta = BETA omega / 2,
# 5e-4 at the first mode (4.6 rad/s), 0.015 at the fastest (150 rad/s); the servos add far more
# (the first mode's zeta is 0.27 with them, validation/model/flexible.py), and c keeps the lumped
# modes' real parts small against RK4's stability (BETA omega^2 dt << 1 at 0.25 ms)
BETA = 2.0e-4  # [s]


def link_mass_split() -> tuple[float, float]:
    """(tube mass m_t, mid-length mass m_c) [kg] such that the composite link has Table 1's mass
    and transverse inertia about its CoM.

    The tube (uniform, length L) contributes m_t L^2 / 12 about the link CoM (its segments' own
    inertias plus their parallel-axis terms sum to exactly that) plus half its axial inertia
    (thin wall: Iyy = Ixx / 2 + m l^2 / 12 per segment); the compact mass sits at the CoM with
    an isotropic inertia equal to its axial share. Axial shares in proportion to mass:
    Ixx_t = 0.35 m_t / 60, Ixx_c = 0.35 m_c / 60. So
    m_t L^2 / 12 + Ixx_t / 2 + Ixx_c = 14.4 with m_c = 60 - m_t."""
    a = LINK_LENGTH**2 / 12 + LINK_IXX / LINK_MASS / 2 - LINK_IXX / LINK_MASS
    m_t = (LINK_IYY - LINK_IXX) / a
    return m_t, LINK_MASS - m_t


def bending_stiffness() -> tuple[float, float, float]:
    """(EI [N m^2], wall thickness t [m], area moment I [m^4]) of the tube: the wall area from
    the tube mass, A = m_t / (rho L) = pi (r_o^2 - r_i^2), and I = pi (r_o^4 - r_i^4) / 4."""
    m_t, _ = link_mass_split()
    area = m_t / (RHO_ALUMINIUM * LINK_LENGTH)
    r_i = math.sqrt(TUBE_RADIUS**2 - area / math.pi)
    area_moment = math.pi * (TUBE_RADIUS**4 - r_i**4) / 4
    return E_ALUMINIUM * area_moment, TUBE_RADIUS - r_i, area_moment


def segments(n: int) -> list[tuple[float, float, float, tuple[float, float, float]]]:
    """The n + 1 rigid segments of one link (Hencky chain with n springs): per segment
    (start x [m], mass [kg], CoM x in the segment frame [m], (Ixx, Iyy, Izz) about its CoM)."""
    m_t, m_c = link_mass_split()
    L, seg = LINK_LENGTH, LINK_LENGTH / n
    bounds = [0.0, *[(i - 0.5) * seg for i in range(1, n + 1)], L]
    x_c = L / 2
    out = []
    for s, (a, b) in enumerate(itertools.pairwise(bounds)):
        ln = b - a
        mt = m_t * ln / L
        ixx_t = LINK_IXX * mt / LINK_MASS
        parts = [(mt, 0.5 * ln, ixx_t, ixx_t / 2 + mt * ln**2 / 12)]
        # the compact mass: in the segment that contains mid-length (at a spring: the distal one)
        last = s == len(bounds) - 2
        if a <= x_c < b or (last and x_c == b):
            ixx_c = LINK_IXX * m_c / LINK_MASS
            parts.append((m_c, x_c - a, ixx_c, ixx_c))
        mass = sum(p[0] for p in parts)
        com = sum(p[0] * p[1] for p in parts) / mass
        ixx = sum(p[2] for p in parts)
        iyy = sum(p[3] + p[0] * (p[1] - com) ** 2 for p in parts)
        out.append((a, mass, com, (ixx, iyy, iyy)))
    return out


def _f(x: float) -> str:
    return f"{x:.12g}"


def _link_lines(link: int, n: int, k: float, c: float, depth: int, pos: str,
                first_joint: list[str], inner) -> list[str]:
    """Nested bodies of one flexible link at nesting ``depth`` (2 spaces each); ``inner(depth,
    end)`` gives the lines that go into the last segment (the next link or the ee site), ``end``
    the link's tip in the last segment's frame [m]."""
    segs = segments(n)
    lines: list[str] = []
    for s, (a, mass, com, (ixx, iyy, izz)) in enumerate(segs):
        ind = "  " * (depth + s)
        seg_len = (segs[s + 1][0] if s + 1 < len(segs) else LINK_LENGTH) - a
        if s == 0:
            lines.append(f'{ind}<body name="link{link}" pos="{pos}">')
            lines += [ind + "  " + x for x in first_joint]
        else:
            lines.append(f'{ind}<body name="link{link}_seg{s}" pos="{_f(a - segs[s - 1][0])} 0 0">')
            lines.append(f'{ind}  <joint name="link{link}_flex{s}" class="elastic" '
                         f'stiffness="{_f(k)}" damping="{_f(c)}"/>')
        lines.append(f'{ind}  <inertial pos="{_f(com)} 0 0" mass="{_f(mass)}" '
                     f'diaginertia="{_f(ixx)} {_f(iyy)} {_f(izz)}"/>')
        name = f"link{link}_geom" if s == 0 else f"link{link}_seg{s}_geom"
        lines.append(f'{ind}  <geom name="{name}" class="visual" type="capsule" '
                     f'fromto="0 0 0 {_f(seg_len)} 0 0" size="0.1"/>')
    lines += inner(depth + len(segs), _f(LINK_LENGTH - segs[-1][0]))
    lines += ["  " * (depth + s) + "</body>" for s in reversed(range(len(segs)))]
    return lines


def model_xml(n: int = N_SPRINGS, stiffness_scale: float = 1.0) -> str:
    """The MJCF text of the flexible seed arm with ``n`` springs per flexible link and the
    springs' stiffness and damping scaled by ``stiffness_scale``."""
    EI, t, area_moment = bending_stiffness()
    m_t, m_c = link_mass_split()
    seg = LINK_LENGTH / n  # [m] spacing of the springs
    k = stiffness_scale * EI / seg
    c = BETA * k
    j2 = ["<!-- joint2: shoulder pitch, as seed_3dof.xml -->",
          '<joint name="joint2" type="hinge" axis="0 1 0" range="-1.4 0.1"/>']
    j3 = ["<!-- joint3: elbow pitch at the end of link2, as seed_3dof.xml -->",
          '<joint name="joint3" type="hinge" axis="0 1 0" range="1.0 2.6"/>']

    def ee(depth: int, end: str) -> list[str]:
        ind = "  " * depth
        return [f"{ind}<!-- end effector at the tip of link3 (3.5 m from joint3) -->",
                f'{ind}<site name="ee" pos="{end} 0 0" size="0.05"/>']

    def link3(depth: int, end: str) -> list[str]:
        return ["  " * depth + "<!-- link3 at the tip of link2 (3.5 m from joint2) -->",
                *_link_lines(3, n, k, c, depth, f"{end} 0 0", j3, ee)]

    link2 = "\n".join(["        <!-- link2 on top of link1 (0.25 m riser) -->",
                       *_link_lines(2, n, k, c, 4, "0 0 0.25", j2, link3)])
    seg_table = "\n".join(
        f"      segment {s}: starts at x = {_f(a)} m, mass {mass:.6g} kg, CoM x = {com:.6g} m "
        f"(segment frame), I = ({ixx:.6g}, {iyy:.6g}, {izz:.6g}) kg m^2"
        for s, (a, mass, com, (ixx, iyy, izz)) in enumerate(segments(n)))
    return f"""<!--
  seed_3dof_flexible.xml: WRITTEN BY models/flexible_beam.py
  (python -m freefloat.models.flexible_beam); edit that module, not this file
  (tests/model/test_flexible.py checks they agree).

  The seed arm (seed_3dof.xml, Table 1 of Liu, Zhang, Tang 1996) with links 2 and 3 flexible:
  the paper's quasi-rigid premise (a flexible arm controlled as if rigid) made testable.
  Base, link1, joint1..3, their ranges, servos and motors, the home pose: as seed_3dof.xml.

  Each of links 2 and 3 is a lumped Euler-Bernoulli beam (Hencky bar chain): {n} passive hinges
  (class "elastic", about the link's y axis: bending in the arm's plane; out-of-plane bending and
  torsion are left rigid) at x_i = (i - 1/2) l, l = L / {n} = {_f(seg)} m, joining {n + 1} rigid
  segments (lengths l/2, l, ..., l, l/2). Spring stiffness k = EI / l: a beam segment of length l
  under a moment M turns by M l / EI.
  - Material (chosen): aluminium 6061-T6, E = {E_ALUMINIUM:.4g} Pa, rho = {RHO_ALUMINIUM:g} kg/m^3.
  - Cross-section (chosen): circular tube, outer radius r_o = {TUBE_RADIUS:g} m, wall
    t = {t * 1e3:.4g} mm from the tube's mass (area A = m_t / (rho L) = pi (r_o^2 - r_i^2)),
    area moment I = pi (r_o^4 - r_i^4) / 4 = {area_moment:.4g} m^4, EI = {EI:.6g} N m^2.
    A slender boom: first elastic mode a few Hz (large space arms: 0.1-5 Hz), fastest lumped
    mode inside RK4's stability at 1 ms (a 0.1 m tube of the same mass: 26x stiffer).
  - k = EI / l = {_f(EI / seg)} N m/rad (x stiffness_scale; this file: {stiffness_scale:g}).
  - Damping (chosen): stiffness-proportional, c = beta k, beta = {BETA:g} s (a material loss
    property; scaled with k).
  - Spring reference: 0 (straight link); the elastic joints' ranges (+-0.5 rad) are never reached.

  Mass (Table 1 per link: 60 kg, CoM at 1.75 m, I = (0.35, 14.4, 14.4) kg m^2 about the CoM):
  a uniform 60 kg rod would have 61.25 kg m^2, so the link is a uniform tube of m_t = {m_t:.6g} kg
  carrying a compact mass m_c = {m_c:.6g} kg at mid-length (x = 1.75 m; the segment that holds
  it is the one starting there or containing it). m_t solves m_t L^2/12 + Ixx_t/2 + Ixx_c = 14.4
  (tube segments: Iyy = Ixx/2 + m l^2/12; compact mass: isotropic, its axial share), axial
  inertia 0.35 kg m^2 shared in proportion to mass. At rest each link's composite mass, CoM and
  inertia equal Table 1's (checked to 1e-12 by tests/model/test_flexible.py). Per link:
{seg_table}
-->
<mujoco model="seed_3dof_flexible">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 0" integrator="RK4" timestep="0.00025"/>
  <!-- free-floating (no gravity), RK4 as seed_3dof.xml. timestep 0.25 ms, not 1 ms: the servos
       damp each chain's light root segment against its spring, a mode of 2.9/ms at home, so
       lambda dt = 0.73 here and 2.9 at 1 ms, beyond RK4's stability (2.785) -->

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
    <!-- class "elastic": the passive spring hinges the loader accepts without an actuator
         (models/README.md); the harness's controller never sees them -->
    <default class="elastic">
      <joint type="hinge" axis="0 1 0" range="-0.5 0.5" springref="0"/>
    </default>
  </default>

  <worldbody>
    <body name="base">
      <freejoint name="base_free"/>
      <!-- Table 1, body 0, as seed_3dof.xml -->
      <inertial pos="0 0 0" mass="2500" diaginertia="2800 2800 2140"/>
      <geom name="base_geom" class="visual" type="box" size="1.75 1.75 1.75" rgba="0.7 0.7 0.8 1"/>
      <site name="base_site" pos="0 0 0" size="0.05"/>
      <body name="link1" pos="0 0 1.75">
        <!-- joint1: waist, as seed_3dof.xml -->
        <joint name="joint1" type="hinge" axis="0 0 1" range="-1.5707963 1.5707963"/>
        <!-- Table 1, body 1: 20 kg riser of 0.25 m, rigid -->
        <inertial pos="0 0 0.125" mass="20" diaginertia="0.1 0.1 0.1"/>
        <geom name="link1_geom" class="visual" type="cylinder" fromto="0 0 0 0 0 0.25" size="0.15"/>
{link2}
      </body>
    </body>
  </worldbody>

  <!-- servos and motors on the actuated joints only, as seed_3dof.xml (kv sized there for the
       rigid arm: the controller's model) -->
  <actuator>
    <velocity name="joint1_vel" joint="joint1" kv="3400"/>
    <velocity name="joint2_vel" joint="joint2" kv="5400"/>
    <velocity name="joint3_vel" joint="joint3" kv="3500"/>
    <motor name="joint1_motor" joint="joint1" gear="1" ctrlrange="-200 200"/>
    <motor name="joint2_motor" joint="joint2" gear="1" ctrlrange="-200 200"/>
    <motor name="joint3_motor" joint="joint3" gear="1" ctrlrange="-200 200"/>
  </actuator>

  <keyframe>
    <!-- seed_3dof.xml's home, links straight (elastic joints at their spring reference 0) -->
    <key name="home" qpos="0 0 0 1 0 0 0 0 -0.6 {' '.join(['0'] * n)} 1.9 {' '.join(['0'] * n)}"/>
  </keyframe>
</mujoco>
"""


SHIPPED = Path(__file__).resolve().parent / "seed_3dof_flexible.xml"


def write(path: Path = SHIPPED, n: int = N_SPRINGS, stiffness_scale: float = 1.0) -> Path:
    """Write the model file (default: the shipped one)."""
    path.write_text(model_xml(n, stiffness_scale))
    return path


if __name__ == "__main__":
    print(write())
