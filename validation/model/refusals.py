"""Every refusal of a model file, one module: what the harness's analytic model does not cover.

A refusal is a :class:`~freefloat.validation.errors.ModelError` naming the file, the element
(its name, or ``'#i'`` for an unnamed one, and its line when the file says it) and the fix.
:func:`freefloat.validation.model.loader.load_model` applies them all:

- every number in the file finite (no nan/inf) and a positive timestep [s];
- the root joint must be a free joint on a body of the world; every other joint a hinge or
  slide, at most one per body; one kinematic tree; no equality constraints (closed chains);
- gravity must be zero (the momentum model has no external force);
- no geom may collide with anything (contacts are external or impulsive forces), unless the
  caller opts in with ``allow_contacts=True`` (the harness then disables momentum checks);
- every body has positive mass and a physical inertia (positive, triangle inequality);
- no joint armature (MuJoCo adds it to the mass matrix but no body carries that momentum);
- actuators: ``<velocity>`` servos (one per joint) and ``<motor>`` actuators only
  (:func:`check_actuator_types`); position servos and every other type are refused by name;
- both engines read the same mass properties and joints (``validation/model/identity.py``);
- the end-effector site exists;
- a joint without an actuator only where the model marks it elastic (:func:`_elastic_joints`):
  a passive spring hinge in the MJCF default class ``"elastic"`` (a flexible link's lumped
  beam), with positive stiffness and no actuator. The harness's controller never sees them
  (it drives the other, actuated joints); the predictions and checks use them all.

The element-location helpers (:func:`_line_of`, :func:`_inertial_where`,
:func:`_actuator_where`, :func:`_mujoco_element`) find the element in the file's text; masses
are in kg, inertias in kg m^2 (principal, at the body's centre of mass), gravity in m/s^2.
"""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np

from freefloat.controller.conventions import FREE_NQ, FREE_NV
from freefloat.validation.errors import MissingSiteError, ModelError
from freefloat.validation.model import identity

_FREE, _BALL, _SLIDE, _HINGE = (int(mujoco.mjtJoint.mjJNT_FREE), int(mujoco.mjtJoint.mjJNT_BALL),
                              int(mujoco.mjtJoint.mjJNT_SLIDE), int(mujoco.mjtJoint.mjJNT_HINGE))
_TRIANGLE_RTOL = 1e-9  # MuJoCo's own check is A + B >= C up to rounding of the compiled values


def _outside_defaults(text: str) -> str:
    """``text`` with every ``<default>`` section blanked (same length, lines kept): the
    element tags left are those of real elements, in document (= MuJoCo id) order."""
    def blank(mt: re.Match) -> str:
        return re.sub(r"[^\n]", " ", mt.group(0))
    return re.sub(r"<default\b.*</default>", blank, text, flags=re.DOTALL)


def _line_of(text: str, tag: str, name: str | None = None) -> str:
    """' (line N)' of the first ``<tag ...`` (with ``name="..."`` if given) in ``text``, or ''.

    An unnamed element (``name`` '#i', as :func:`_name` calls it) is found as the i-th ``<tag``
    outside ``<default>``: MuJoCo numbers elements in document order (the free joint of the
    root counts among the joints)."""
    if name and name.startswith("#") and name[1:].isdigit():
        body = _outside_defaults(text)
        tags = [tag, "freejoint"] if tag == "joint" else [tag]
        hits = list(re.finditer(rf"<({'|'.join(tags)})\b", body))
        i = int(name[1:]) - (1 if tag == "body" else 0)  # body 0 is the world
        if 0 <= i < len(hits):
            return f" (line {text.count(chr(10), 0, hits[i].start()) + 1})"
        return ""
    pat = rf"<{tag}\b[^>]*" + (rf"\bname\s*=\s*[\"']{re.escape(name)}[\"']" if name else "")
    m = re.search(pat, text)
    return f" (line {text.count(chr(10), 0, m.start()) + 1})" if m else ""


def _inertial_where(text: str, body: str) -> str:
    """``body 'NAME' <inertial> (line N)`` pointing at the body's own ``<inertial>`` (before any
    child body), else ``body 'NAME' (line N)`` (its mass properties then come from its geoms)."""
    own = re.search(rf"<body\b[^>]*\bname\s*=\s*[\"']{re.escape(body)}[\"']", text)
    if own is None:
        return f"body '{body}'{_line_of(text, 'body', body)}"
    nxt = re.search(r"<inertial\b|<body\b|</body>", text[own.end():])
    if nxt and nxt.group(0) == "<inertial":
        at = own.end() + nxt.start()
        return f"body '{body}' <inertial> (line {text.count(chr(10), 0, at) + 1})"
    return f"body '{body}' (line {text.count(chr(10), 0, own.start()) + 1})"


def _name(m: mujoco.MjModel, obj: mujoco.mjtObj, i: int) -> str:
    return mujoco.mj_id2name(m, obj, i) or f"#{i}"


def _mujoco_element(msg: str, text: str) -> str:
    """The element MuJoCo's compile error names (``Element name 'X', id I, line N``), pointing
    at the body's ``<inertial>`` when the error is about mass or inertia; '' if none."""
    hit = re.search(r"Element name '([^']*)', id \d+, line (\d+)", msg)
    if hit is None:
        return ""
    if re.search(r"\b(mass|inertia)\b", msg) and re.search(r"<body\b[^>]*name\s*=\s*[\"']"
                                                           f"{re.escape(hit.group(1))}[\"']",
                                                           text):
        return _inertial_where(text, hit.group(1))
    tag = re.match(r"\s*<\s*(\w+)", text.splitlines()[int(hit.group(2)) - 1]
                   if int(hit.group(2)) <= text.count("\n") + 1 else "")
    return f"{tag.group(1) if tag else 'element'} '{hit.group(1)}' (line {hit.group(2)})"


def _check_tree(m: mujoco.MjModel, path: str, text: str) -> None:
    if m.njnt == 0 or m.jnt_type[0] != _FREE or m.body_parentid[m.jnt_bodyid[0]] != 0:
        raise ModelError(path, "root joint", "the root body has no free joint; the harness "
                         "models a free-floating base.",
                         "make the base the first body of <worldbody> and give it <freejoint/>.")
    base = int(m.jnt_bodyid[0])
    for b in range(1, m.nbody):
        if m.body_rootid[b] != base:
            nm = _name(m, mujoco.mjtObj.mjOBJ_BODY, b)
            root = int(m.body_rootid[b])
            floats = m.body_jntnum[root] > 0 and m.jnt_type[m.body_jntadr[root]] == _FREE
            fix = ("a second free body (a target to capture or strike) goes in its own MJCF "
                   "file, named by the scenario's [[target]] model = \"...\" "
                   "(models/README.md, Targets); a part of the robot goes under the base body."
                   if floats else "attach it under the base body.")
            raise ModelError(path, f"body '{nm}'{_line_of(text, 'body', nm)}",
                             "is not part of the base's kinematic tree; the robot's file holds "
                             "one tree.", fix)
        if m.body_jntnum[b] > 1:
            nm = _name(m, mujoco.mjtObj.mjOBJ_BODY, b)
            raise ModelError(path, f"body '{nm}'{_line_of(text, 'body', nm)}",
                             f"has {m.body_jntnum[b]} joints; at most one joint per body is "
                             "supported.", "split it into a chain of bodies, one joint each.")
    for j in range(1, m.njnt):
        t = int(m.jnt_type[j])
        if t not in (_HINGE, _SLIDE):
            nm = _name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
            kind = "free" if t == _FREE else "ball"
            raise ModelError(path, f"joint '{nm}'{_line_of(text, 'joint', nm)}",
                             f"is a {kind} joint; only the root may be free and the others must "
                             "be hinge or slide joints.",
                             "replace a ball joint by three hinges in a chain of bodies.")
        if not mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j):
            raise ModelError(path, f"joint '#{j}'{_line_of(text, 'joint', f'#{j}')}",
                             "has no name; the two engines' joints are matched by name "
                             "(Pinocchio invents one, MuJoCo has none).",
                             'give it a name (any name: <joint name="..."/>).')
        if m.dof_armature[m.jnt_dofadr[j]] != 0:
            nm = _name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
            raise ModelError(path, f"joint '{nm}'{_line_of(text, 'joint', nm)}",
                             f"has armature={m.dof_armature[m.jnt_dofadr[j]]:g}; MuJoCo adds "
                             "it to the mass matrix but no body carries its momentum, so the "
                             "momentum model would not hold.",
                             "remove armature (model rotor inertia as a body if needed).")
    if m.neq > 0:
        raise ModelError(path, f"equality constraint{_line_of(text, 'equality')}",
                         f"the model has {m.neq} equality constraint(s) (closed chains or "
                         "welds); only open serial/tree chains are supported.",
                         "remove the <equality> section.")


_FINITE_FIELDS = (  # (MjModel field, object type, what to call it)
    ("body_pos", mujoco.mjtObj.mjOBJ_BODY, "body", "pos"),
    ("body_quat", mujoco.mjtObj.mjOBJ_BODY, "body", "quat"),
    ("body_ipos", mujoco.mjtObj.mjOBJ_BODY, "body", "inertial pos"),
    ("body_mass", mujoco.mjtObj.mjOBJ_BODY, "body", "mass"),
    ("body_inertia", mujoco.mjtObj.mjOBJ_BODY, "body", "inertia"),
    ("jnt_axis", mujoco.mjtObj.mjOBJ_JOINT, "joint", "axis"),
    ("jnt_pos", mujoco.mjtObj.mjOBJ_JOINT, "joint", "pos"),
    ("site_pos", mujoco.mjtObj.mjOBJ_SITE, "site", "pos"),
    ("site_quat", mujoco.mjtObj.mjOBJ_SITE, "site", "quat"),
    ("geom_pos", mujoco.mjtObj.mjOBJ_GEOM, "geom", "pos"),
    ("geom_quat", mujoco.mjtObj.mjOBJ_GEOM, "geom", "quat"),
    ("jnt_range", mujoco.mjtObj.mjOBJ_JOINT, "joint", "range"),
    ("key_qpos", mujoco.mjtObj.mjOBJ_KEY, "key", "qpos"),
    ("key_qvel", mujoco.mjtObj.mjOBJ_KEY, "key", "qvel"),
    ("key_ctrl", mujoco.mjtObj.mjOBJ_KEY, "key", "ctrl"),
    ("geom_size", mujoco.mjtObj.mjOBJ_GEOM, "geom", "size"),
    ("actuator_gainprm", mujoco.mjtObj.mjOBJ_ACTUATOR, "actuator", "gain"),
    ("actuator_biasprm", mujoco.mjtObj.mjOBJ_ACTUATOR, "actuator", "bias"),
)


_NON_FINITE_ATTR = re.compile(r"""(\w+)\s*=\s*["'][^"']*?\b(nan|[+-]?inf(inity)?)\b""",
                              re.IGNORECASE)


def _check_finite(m: mujoco.MjModel, path: str, text: str) -> None:
    # MuJoCo accepts 'nan'/'inf' in attributes with only a printed warning, and some of them
    # (an inertial pos, say) vanish from the compiled model yet poison the simulation.
    hit = _NON_FINITE_ATTR.search(text)
    if hit:
        line = text.count("\n", 0, hit.start()) + 1
        tag = text.rfind("<", 0, hit.start())
        elem = re.match(r"<\s*(\w+)", text[tag:]) if tag >= 0 else None
        raise ModelError(path, f"{elem.group(1) if elem else 'element'} attribute "
                         f"'{hit.group(1)}' (line {line})", f"contains {hit.group(2)!r}.",
                         "give finite numbers (no nan/inf).")
    ts = float(m.opt.timestep)
    if not (np.isfinite(ts) and ts > 0):
        raise ModelError(path, f"option/timestep{_line_of(text, 'option')}",
                         f"timestep is {ts:g} s; it must be a positive finite number.",
                         'set e.g. <option timestep="0.001"/>.')
    for field, obj, kind, attr in _FINITE_FIELDS:
        arr = np.asarray(getattr(m, field))
        bad = ~np.isfinite(arr.reshape(len(arr), -1)).all(axis=1) if len(arr) else []
        if np.any(bad):
            i = int(np.argmax(bad))
            nm = _name(m, obj, i)
            raise ModelError(path, f"{kind} '{nm}'{_line_of(text, kind, nm)}",
                             f"its {attr} is not finite ({arr[i].tolist()}).",
                             "give finite numbers (no nan/inf).")


def _check_gravity(m: mujoco.MjModel, path: str, text: str) -> None:
    if np.any(m.opt.gravity != 0):
        g = " ".join(f"{x:g}" for x in m.opt.gravity)
        raise ModelError(path, f"option/gravity{_line_of(text, 'option')}",
                         f"gravity is '{g}' [m/s^2]; a free-floating system in orbit has none "
                         "in the analytic model.", 'set <option gravity="0 0 0"/>.')


def _check_contacts(m: mujoco.MjModel, path: str, text: str) -> None:
    if m.npair > 0:
        raise ModelError(path, f"contact/pair{_line_of(text, 'pair')}",
                         "explicit contact pairs are external/impulsive forces the analytic "
                         "model does not have.",
                         "remove <contact><pair>, or opt in to contacts (disables momentum "
                         "checks).")
    can = (m.geom_contype[:, None] & m.geom_conaffinity[None, :]) != 0
    can = can | can.T
    # MuJoCo's filters act on weld groups (bodies joined without a joint count as one) and
    # never exempt a pair whose parent is the world (docs: Computation, collision detection).
    w = m.body_weldid[m.geom_bodyid]
    pw = m.body_weldid[m.body_parentid[w]]
    same = w[:, None] == w[None, :]
    parent_child = (((pw[:, None] == w[None, :]) | (pw[None, :] == w[:, None]))
                    & (w[:, None] != 0) & (w[None, :] != 0))
    filt = not (m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
    mask = can & ~same & ~(parent_child & filt)
    if mask.any():
        i, k = map(int, np.argwhere(mask)[0])
        gi, gk = _name(m, mujoco.mjtObj.mjOBJ_GEOM, i), _name(m, mujoco.mjtObj.mjOBJ_GEOM, k)
        world = " (a world geom)" if 0 in (m.geom_bodyid[i], m.geom_bodyid[k]) else ""
        raise ModelError(path, f"geom '{gi}'{_line_of(text, 'geom', gi)}",
                         f"can collide with geom '{gk}'{world}; contacts are external/impulsive "
                         "forces the analytic model does not have.",
                         'set contype="0" conaffinity="0" on every geom (e.g. in a default '
                         "class), or opt in to contacts (disables momentum checks).")


def _check_inertia(m: mujoco.MjModel, path: str, text: str) -> None:
    for b in range(1, m.nbody):
        nm = _name(m, mujoco.mjtObj.mjOBJ_BODY, b)
        where = _inertial_where(text, nm)
        mass, inertia = float(m.body_mass[b]), np.sort(m.body_inertia[b])
        if not mass > 0:
            raise ModelError(path, where, f"mass is {mass:g} [kg]; every body must have positive "
                             "mass.", "give it an <inertial mass=...> > 0.")
        if not inertia[0] > 0:
            raise ModelError(path, where, f"principal inertia {inertia.tolist()} [kg m^2] is not "
                             "positive.", "give it a positive diaginertia.")
        if inertia[0] + inertia[1] < inertia[2] * (1 - _TRIANGLE_RTOL):
            raise ModelError(path, where, f"principal inertia {inertia.tolist()} [kg m^2] violates "
                             "the triangle inequality A + B >= C (no real body has it).",
                             "correct the diaginertia/fullinertia values.")


def _refuse_difference(path: str, text: str, d: identity.Difference,
                       cause: tuple[str, str, bool] | None) -> None:
    kind, _, rest = d.element.partition(" ")
    nm = rest.split(" ")[0].strip("'")
    where = (_inertial_where(text, nm) + d.element[len(f"body '{nm}'"):] if kind == "body"
             else f"{d.element}{_line_of(text, kind, nm)}")
    problem = (f"MuJoCo and Pinocchio disagree on its {d.quantity}: MuJoCo "
               f"{identity.fmt(d.value_mj)}, Pinocchio {identity.fmt(d.value_pin)} (relative "
               f"gap {d.rel:.3g} > {identity.RTOL:g}); the analytic model would not describe "
               "what MuJoCo integrates.")
    if cause is None:
        fix = ("give every body an explicit <inertial pos=... mass=... diaginertia=...> (a "
               "body without one gets its mass from its geoms in MuJoCo and none in "
               "Pinocchio), and no compiler option that rewrites mass properties.")
    else:
        option, said, proven = cause
        name = option.split("=")[0]
        problem += ((" The cause is" if proven else " The file sets") +
                    f" <compiler {option}>{_line_of(text, 'compiler')}: MuJoCo's compiler "
                    "rewrites mass properties with it, Pinocchio does not.")
        if said:
            problem += f" Without it MuJoCo refuses the file: {said}"
        fix = (f"remove {name} from <compiler> and write the mass properties it would have "
               "computed yourself" + (" (correct the values MuJoCo refuses, e.g. an inertia "
                                      "violating A + B >= C)." if said else "."))
    raise ModelError(path, where, problem, fix)


_ACTUATOR_TAGS = ("motor", "position", "velocity", "general", "intvelocity", "damper",
                  "cylinder", "muscle", "adhesion", "plugin")


def _actuator_where(m: mujoco.MjModel, text: str, a: int) -> str:
    """``actuator 'NAME' <tag> (line N)`` (or ``'#i'``): the a-th actuator element of the file
    (MuJoCo numbers them in document order)."""
    nm = _name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
    body = _outside_defaults(text)
    tags = "|".join(_ACTUATOR_TAGS)
    hits = [(sec.start() + h.start(), h.group(1))
            for sec in re.finditer(r"<actuator\b.*?</actuator>", body, flags=re.DOTALL)
            for h in re.finditer(rf"<({tags})\b", sec.group(0))]
    if a < len(hits):
        at, tag = hits[a]
        return f"actuator '{nm}' <{tag}> (line {text.count(chr(10), 0, at) + 1})"
    return f"actuator '{nm}'"


def actuator_kind(m: mujoco.MjModel, a: int) -> str:
    """What actuator ``a`` is, from its compiled parameters: ``"velocity"`` (force =
    kv (ctrl - qdot)), ``"motor"`` (force = gain ctrl), or a description of anything else."""
    dyn, gain, bias = (int(m.actuator_dyntype[a]), int(m.actuator_gaintype[a]),
                       int(m.actuator_biastype[a]))
    g, b = m.actuator_gainprm[a], m.actuator_biasprm[a]
    if dyn != int(mujoco.mjtDyn.mjDYN_NONE):
        return (f"an actuator with internal dynamics ({mujoco.mjtDyn(dyn).name}: intvelocity, "
                "cylinder, muscle or a general dyntype)")
    if gain != int(mujoco.mjtGain.mjGAIN_FIXED):
        return (f"an actuator with gain {mujoco.mjtGain(gain).name} (damper, muscle or a "
                "general gaintype)")
    if bias == int(mujoco.mjtBias.mjBIAS_NONE):
        return "motor"
    if bias == int(mujoco.mjtBias.mjBIAS_AFFINE) and b[0] == 0 and b[1] != 0:
        return f"a position servo (kp = {-b[1]:g}: force = kp (ctrl - q) - kv qdot)"
    if (bias == int(mujoco.mjtBias.mjBIAS_AFFINE) and b[0] == 0 and b[1] == 0
            and b[2] == -g[0] and not np.any(b[3:]) and not np.any(g[1:])):
        return "velocity"
    return (f"a general actuator (gain {g[:3].tolist()}, bias {mujoco.mjtBias(bias).name} "
            f"{b[:3].tolist()})")


def check_actuator_types(m: mujoco.MjModel, path: str, text: str) -> None:
    """Accept the actuators the harness drives and refuse the rest by name.

    Accepted: ``<velocity>`` servos (the rate commands: one per joint, gear 1, on a joint) and
    ``<motor>`` actuators (torques; a ``<general>`` with a fixed gain and no bias is a motor).
    Refused: ``<position>`` (kp: it pulls the joint back to ctrl read as an angle),
    ``<intvelocity>``, ``<damper>``, ``<cylinder>``, ``<muscle>``, ``<adhesion>``, general
    actuators of other gain/bias/dynamics types, and tendon/site transmissions."""
    servo_of: dict[int, int] = {}
    for a in range(m.nu):
        kind = actuator_kind(m, a)
        where = _actuator_where(m, text, a)
        if kind not in ("velocity", "motor"):
            fix = ("replace it by <velocity joint=... kv=...> (ctrl = joint rate [rad/s]; size "
                   "kv from the joint-space inertia, models/README.md) or a <motor> (ctrl = "
                   "torque), or remove it.")
            raise ModelError(path, where, f"is {kind}; the harness drives only <velocity> "
                             "servos (joint rate commands) and <motor> actuators (torques): "
                             "this one would act on the arm with forces the controller does "
                             "not command.", fix)
        if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            trn = mujoco.mjtTrn(int(m.actuator_trntype[a])).name.removeprefix("mjTRN_").lower()
            raise ModelError(path, where, f"acts through a {trn} transmission; the harness "
                             "drives joints directly.", "attach it to a joint (joint=...).")
        j = int(m.actuator_trnid[a, 0])
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            raise ModelError(path, where, "acts on the base's free joint: an external force "
                             "on the free-floating base.", "remove it.")
        if kind == "velocity":
            if m.actuator_gear[a, 0] != 1 or np.any(m.actuator_gear[a, 1:]):
                raise ModelError(path, where, f"has gear {m.actuator_gear[a, 0]:g}; the servo's "
                                 "ctrl would not be the joint rate the controller commands.",
                                 "remove gear (gear 1) and scale kv instead.")
            if j in servo_of:
                first = _actuator_where(m, text, servo_of[j])
                raise ModelError(path, where, f"is a second velocity servo on joint "
                                 f"'{_name(m, mujoco.mjtObj.mjOBJ_JOINT, j)}' (first: {first}); "
                                 "the harness commands one, the other would act as a damper.",
                                 "keep one <velocity> per joint (add the gains).")
            servo_of[j] = a


ELASTIC_CLASS = "elastic"  # the MJCF default class that marks a passive spring joint


def _elastic_joints(m: mujoco.MjModel, path: Path, text: str) -> np.ndarray:
    """(njnt - 1,) True for the joints in the default class ``"elastic"``, each checked: a
    hinge with positive stiffness and no actuator (a servo or motor on it would make it an
    actuated joint the controller does not know of). MuJoCo's compiled model forgets classes,
    so the file is read again as a spec (the same file, no second compile)."""
    out = np.zeros(m.njnt - 1, dtype=bool)
    if ELASTIC_CLASS not in text:  # fast path: no class of that name anywhere in the file
        return out
    spec = mujoco.MjSpec.from_file(str(path))
    marked = {j.name for j in spec.joints if j.classname.name == ELASTIC_CLASS}
    driven = {int(m.actuator_trnid[a, 0]) for a in range(m.nu)
              if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT}
    sp = str(path)
    for j in range(1, m.njnt):
        nm = _name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
        if nm not in marked:
            continue
        where = f"joint '{nm}'{_line_of(text, 'joint', nm)}"
        if m.jnt_type[j] != _HINGE:
            raise ModelError(sp, where, f"is in class {ELASTIC_CLASS!r} but is not a hinge; an "
                             "elastic joint is a bending spring of a lumped beam.",
                             'make it type="hinge", or take it out of the class.')
        if not m.jnt_stiffness[j] > 0:
            raise ModelError(sp, where, f"is in class {ELASTIC_CLASS!r} with stiffness "
                             f"{m.jnt_stiffness[j]:g}; a passive joint without stiffness "
                             "would swing freely, which no controller here accounts for.",
                             'give it stiffness="k" [N m/rad] (and damping), or an actuator '
                             "and no elastic class.")
        if j in driven:
            raise ModelError(sp, where, f"is in class {ELASTIC_CLASS!r} but an actuator drives "
                             "it; elastic joints are passive (the controller does not see "
                             "them).", "remove the actuator, or take the joint out of the class.")
        out[j - 1] = True
    return out


def _check_site(m: mujoco.MjModel, path: str, ee_site: str) -> int:
    """The MuJoCo id of the end-effector site ``ee_site``, refused when the file has none."""
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, ee_site)
    if sid < 0:
        sites = [_name(m, mujoco.mjtObj.mjOBJ_SITE, i) for i in range(m.nsite)]
        raise MissingSiteError(path, ee_site, "the end-effector site does not exist; "
                         f"available sites: {', '.join(sites) or '(none)'}.",
                         "add <site name=...> at the tool tip or choose an existing site.")
    return sid


def _check_joint_names(m: mujoco.MjModel, pm, path: str, names: tuple[str, ...]) -> None:
    """Pinocchio's model ``pm`` reads the same joints (names, nq, nv) as MuJoCo's ``m``."""
    if sorted(pm.names[2:]) != sorted(names) or pm.nv != m.nv or pm.nq != m.nq:
        raise ModelError(path, "joints", f"Pinocchio reads joints {list(pm.names[2:])} but MuJoCo "
                         f"{list(names)}; the two engines disagree on this file.",
                         "name every joint uniquely and avoid MJCF features Pinocchio ignores.")


def _check_joint_order(m: mujoco.MjModel, pm, path: str, names: tuple[str, ...],
                       pin_idx_q: np.ndarray, pin_idx_v: np.ndarray) -> None:
    """Pinocchio's q / v indices of the joints (in MuJoCo order) follow the free joint in
    MuJoCo's order: the two engines' state vectors then map joint for joint."""
    if not (np.array_equal(pin_idx_v, np.arange(FREE_NV, m.nv))
            and np.array_equal(pin_idx_q, np.arange(FREE_NQ, m.nq))):
        raise ModelError(path, "joints", "Pinocchio orders the joints differently from MuJoCo "
                         f"({list(pm.names[2:])} vs {list(names)}).",
                         "write the tree depth-first, one joint per body.")
