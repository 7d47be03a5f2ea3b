"""Random serial chains on a free-floating base, as MJCF text both engines read (test helper).

A chain is declared data (:class:`ChainSpec`): a base with a free joint and ``n`` hinge joints
in series, one per link; every body has an explicit ``<inertial>`` with a random mass, random
principal inertias that satisfy the triangle inequality, a random CoM offset and a random
principal-axis orientation; link offsets, link orientations and joint axes are random; the
end-effector site ``ee`` sits on the last link. Gravity is zero and no geom can collide
(``contype = conaffinity = 0``), so the momentum model applies exactly. No actuators: the
chains are free (torque-free) unless a test applies forces itself.

``load_chain`` writes the text to a file and loads it through the project's loader
(:func:`validation.model.loader.load_model`), which validates it and builds both engines from it.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from freefloat.validation.model.loader import LoadedModel, load_model

MASS_RANGE = (0.5, 50.0)  # [kg] body masses, sampled log-uniformly
GYRATION_RANGE = (0.05, 0.6)  # [m] radius of gyration: principal inertia ~ mass * r^2
LINK_LENGTH_RANGE = (0.3, 1.2)  # [m] distance from one joint to the next
TRIANGLE_MARGIN = 0.05  # keep the largest moment 5 % of the slack away from A + B = C


@dataclass(frozen=True)
class BodyInertia:
    """``<inertial>`` of one body: mass [kg], principal moments [kg m^2] about the CoM,
    CoM position [m] and principal-axis quaternion (w, x, y, z) in the body frame."""

    mass: float
    principal: tuple[float, float, float]
    com: tuple[float, float, float]
    quat: tuple[float, float, float, float]


@dataclass(frozen=True)
class Link:
    """One link: body offset [m] and orientation (w, x, y, z) in its parent, hinge axis (unit,
    link frame) at the body origin, and its inertia."""

    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    axis: tuple[float, float, float]
    inertia: BodyInertia


@dataclass(frozen=True)
class ChainSpec:
    """A free-floating serial chain: base inertia, links from the base outwards, ee site
    position [m] in the last link's frame."""

    base: BodyInertia
    links: tuple[Link, ...]
    ee_pos: tuple[float, float, float]

    @property
    def n(self) -> int:
        """Number of hinge joints."""
        return len(self.links)

    def with_link_mass(self, index: int, factor: float) -> ChainSpec:
        """The same chain with the mass of link ``index`` (0-based) multiplied by ``factor``
        (inertia unchanged; it stays physical since only the mass changes)."""
        links = list(self.links)
        lk = links[index]
        links[index] = replace(lk, inertia=replace(lk.inertia, mass=lk.inertia.mass * factor))
        return replace(self, links=tuple(links))

    def to_mjcf(self) -> str:
        """MJCF text of the chain (2-space indent, every element named)."""
        lines = [
            f'<mujoco model="chain_{self.n}">',
            '  <compiler angle="radian" autolimits="true"/>',
            '  <option gravity="0 0 0" integrator="RK4" timestep="0.001"/>',
            "  <default>",
            '    <geom contype="0" conaffinity="0"/>',
            "  </default>",
            "  <worldbody>",
            '    <body name="base">',
            '      <freejoint name="base_free"/>',
            "      " + _inertial(self.base),
        ]
        indent = "      "
        for i, lk in enumerate(self.links, start=1):
            lines += [
                f'{indent}<body name="link{i}" pos="{_fmt(lk.pos)}" quat="{_fmt(lk.quat)}">',
                f'{indent}  <joint name="joint{i}" type="hinge" axis="{_fmt(lk.axis)}"/>',
                f"{indent}  " + _inertial(lk.inertia),
            ]
            indent += "  "
        lines.append(f'{indent}<site name="ee" pos="{_fmt(self.ee_pos)}"/>')
        for _ in self.links:
            indent = indent[:-2]
            lines.append(f"{indent}</body>")
        lines += ["    </body>", "  </worldbody>", "</mujoco>", ""]
        return "\n".join(lines)


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in values)  # repr: shortest exact decimal


def _inertial(b: BodyInertia) -> str:
    return (f'<inertial pos="{_fmt(b.com)}" quat="{_fmt(b.quat)}" mass="{b.mass!r}" '
            f'diaginertia="{_fmt(b.principal)}"/>')


def random_unit(rng: np.random.Generator, k: int) -> np.ndarray:
    """A uniformly random unit vector in R^k."""
    v = rng.normal(size=k)
    return v / np.linalg.norm(v)


def random_quat(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random unit quaternion (w, x, y, z) with w >= 0."""
    q = random_unit(rng, 4)
    return q if q[0] >= 0 else -q


def random_principal_inertia(rng: np.random.Generator, mass: float) -> tuple[float, ...]:
    """Three principal moments [kg m^2] with each one <= the sum of the other two."""
    a, b = rng.uniform(0.1, 1.0, size=2)
    lo, hi = abs(a - b), a + b
    c = rng.uniform(lo + TRIANGLE_MARGIN * (hi - lo), hi - TRIANGLE_MARGIN * (hi - lo))
    r = rng.uniform(*GYRATION_RANGE)
    moments = mass * r**2 * rng.permutation([a, b, c])
    return tuple(float(x) for x in moments)


def random_body_inertia(rng: np.random.Generator, com_scale: float) -> BodyInertia:
    """Random mass (log-uniform in MASS_RANGE), inertia, CoM offset (~com_scale [m])."""
    mass = float(np.exp(rng.uniform(*np.log(MASS_RANGE))))
    return BodyInertia(mass=mass,
                       principal=random_principal_inertia(rng, mass),
                       com=tuple(float(x) for x in com_scale * rng.normal(size=3)),
                       quat=tuple(float(x) for x in random_quat(rng)))


def random_chain(rng: np.random.Generator, n_joints: int) -> ChainSpec:
    """A random free-floating chain with ``n_joints`` hinges (see the module docstring)."""
    base = random_body_inertia(rng, com_scale=0.2)
    links = []
    for _ in range(n_joints):
        length = rng.uniform(*LINK_LENGTH_RANGE)
        links.append(Link(pos=tuple(float(x) for x in length * random_unit(rng, 3)),
                          quat=tuple(float(x) for x in random_quat(rng)),
                          axis=tuple(float(x) for x in random_unit(rng, 3)),
                          inertia=random_body_inertia(rng, com_scale=0.3)))
    ee = rng.uniform(*LINK_LENGTH_RANGE) * random_unit(rng, 3)
    return ChainSpec(base=base, links=tuple(links), ee_pos=tuple(float(x) for x in ee))


def write_chain(spec: ChainSpec, directory: Path) -> Path:
    """Write the MJCF of ``spec`` into ``directory`` (file named by content hash)."""
    text = spec.to_mjcf()
    path = Path(directory) / f"chain_{hashlib.sha256(text.encode()).hexdigest()[:16]}.xml"
    path.write_text(text)
    return path


def load_chain(spec: ChainSpec, directory: Path) -> LoadedModel:
    """Both engines of ``spec`` through the project's validating loader."""
    return load_model(write_chain(spec, directory))
