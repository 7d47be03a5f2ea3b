"""Bad models: one table of refusals, each case through both routes.

Every case is one edit of the tiny two-link robot (``conftest.VALID_MJCF``) and runs through
``load_model`` (``validation/model/loader.py``: a ModelError whose message starts with the file
path,
then the element, its line, the problem and the fix) and through the ``freefloat run`` console
script as a subprocess (exit 2, no traceback, one ``freefloat: error:`` line, nothing written),
unless the table says why a route does not apply. The messages are asserted as text, because
that is what catches a swapped or vague message.

Bugs these tests found (regressions):
- the loader accepted NaN/inf in the model; the run then crashed (numpy LinAlgError in
  analysis.py, or ValueError from prepare.py's round(nan)) with a traceback, exit 1, leaving
  ``.recording.rrd.<pid>.tmp`` behind (the ``nan-*`` / ``inf-*`` cases);
- a model timestep of -0.001 s was blamed on ``[duration]`` ("0.2 s is shorter than one
  timestep (-0.001 s)"), not on the timestep, with no fix (``negative-timestep``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import mujoco
import pytest
from conftest import (
    BASE_GEOM,
    COLLIDE,
    COMPILER,
    FLOOR,
    JOINT1,
    JOINT2,
    LINK2_GEOM,
    VALID_MJCF,
    assert_load_refused,
    assert_refused,
    edit,
    line_of,
    scenario,
)

from freefloat.validation.results.outputs import SUMMARY

DIR = "DIR"  # the model path is a directory


@dataclass(frozen=True)
class Bad:
    id: str
    mjcf: str | bytes | None  # the model file's content; None: no file; DIR: a directory
    patterns: tuple[str, ...]  # fragments of both routes' message
    loader: tuple[str, ...] = ()  # fragments of the loader's message only
    cli: tuple[str, ...] = ()  # fragments of the CLI's message only
    cli_file: str = "robot.xml"  # the file the CLI's message starts with
    ee_site: str | None = None  # load_model(ee_site=...) / scenario key ee_site = "..."
    absent: tuple[str, ...] = ()  # text neither message may contain
    mujoco_compiles: bool = False  # MuJoCo accepts it: the refusal is the loader's own check
    routes: tuple[str, ...] = ("loader", "cli")
    why: str = ""  # why a route is left out


def _cases() -> list[Bad]:
    v = VALID_MJCF
    link1, link2 = line_of(v, 'body name="link1"'), line_of(v, 'body name="link2"')
    not_xml = "this is not XML\nat all\n"
    unclosed = edit(v, '<site name="ee" pos="1 0 0"/>', '<site name="ee" pos="1 0 0">')
    ee_line = line_of(unclosed, '<site name="ee"')
    bad_size = edit(v, 'fromto="0 0 0 1 0 0" size="0.04"', 'fromto="0 0 0 1 0 0" size="abc"')
    nested_free = edit(v, JOINT1, '<freejoint name="joint1"/>')
    debris = edit(v, "  </worldbody>", '    <body name="debris" pos="5 0 0">\n      '
                  '<freejoint name="debris_free"/>\n      <inertial pos="0 0 0" mass="1" '
                  'diaginertia="1 1 1"/>\n    </body>\n  </worldbody>')
    post = edit(v, "  </worldbody>", '    <body name="post" pos="5 0 0">\n      <inertial '
                'pos="0 0 0" mass="1" diaginertia="1 1 1"/>\n    </body>\n  </worldbody>')
    eq = edit(v, "</actuator>\n", '</actuator>\n  <equality>\n    <connect name="loop" '
              'body1="link2" body2="world" anchor="1 0 0"/>\n  </equality>\n')
    floor = edit(edit(v, "<worldbody>", FLOOR), LINK2_GEOM, f"{LINK2_GEOM} {COLLIDE}")
    links = edit(edit(v, BASE_GEOM, f"{BASE_GEOM} {COLLIDE}"), LINK2_GEOM,
                 f"{LINK2_GEOM} {COLLIDE}")
    no_class = edit(edit(v, BASE_GEOM, '<geom name="base_geom"'), LINK2_GEOM,
                    '<geom name="link2_geom"')
    pair = edit(v, "</actuator>\n", '</actuator>\n  <contact>\n    <pair geom1="base_geom" '
                'geom2="link2_geom"/>\n  </contact>\n')
    massless = edit(v, '<site name="ee" pos="1 0 0"/>',
                    '<body name="tool" pos="1 0 0">\n            <site name="ee"/>\n'
                    '          </body>')
    no_sites = edit(edit(v, '      <site name="base_site"/>\n', ""),
                    '          <site name="ee" pos="1 0 0"/>\n', "")
    balance = edit(edit(v, COMPILER, COMPILER.replace("/>", ' balanceinertia="true"/>')),
                   'diaginertia="0.00625 0.42 0.42"', 'diaginertia="0.00625 0.2 0.42"')
    no_inertial = edit(v, '          <inertial pos="0.5 0 0" mass="5" diaginertia="0.00625 '
                       '0.42 0.42"/>\n', "")
    BOX = 'type="box"'
    V2 = '<velocity name="joint2_vel" joint="joint2" kv="13"/>'
    unnamed = edit(edit(v, BASE_GEOM, '<geom'), LINK2_GEOM, '<geom name="link2_geom"')
    mass_error = ("MuJoCo rejects the model: Error: mass and inertia of moving bodies must be "
                  rf"larger than mjMINVAL Element name 'link2', id 3, line {link2}\b")
    nonfinite = [  # (id, old, new): one non-finite number in a position, axis, gain or option
        ("nan-body-pos", '<body name="link2" pos="1 0 0">', '<body name="link2" pos="nan 0 0">'),
        ("nan-joint-axis", JOINT2, JOINT2.replace('axis="0 0 1"', 'axis="nan 0 1"')),
        ("inf-site-pos", '<site name="ee" pos="1 0 0"/>', '<site name="ee" pos="inf 0 0"/>'),
        ("inf-actuator-kv", 'kv="13"', 'kv="inf"'),
        ("nan-option-timestep", 'timestep="0.001"', 'timestep="nan"'),
        ("nan-base-inertial-pos", '<inertial pos="0 0 0" mass="100"',
         '<inertial pos="nan 0 0" mass="100"'),
    ]
    return [
        # ------------------------------------------------ files that are not MJCF
        Bad("model-not-found", None, (r"robot\.xml.? (model file )?not found",),
            loader=(r"robot\.xml: model file not found\. Fix: pass an existing",),
            cli=(r"s\.toml: \[model\] model file 'robot\.xml' not found: tried .*robot\.xml\. "
                 r"A path is relative to the scenario file's folder",), cli_file="s.toml"),
        Bad("model-is-a-directory", DIR, (r"robot\.xml: is a directory",
                                          r"(not found|not a file|directory)")),
        Bad("empty-file", "", (r"MuJoCo rejects the model: .*empty file",)),
        Bad("not-xml", not_xml, (r"robot\.xml: MuJoCo rejects the model: XML parse error.*"
                                 r"Line number=1",)),
        Bad("not-utf8", b"\xff\xfe<mujoco>\x80</mujoco>",
            (r"robot\.xml: not a UTF-8 text file \(invalid start byte at byte 0\)",)),
        Bad("truncated-xml", v[:v.index("<inertial", v.index("link1"))] + "<inertial pos=",
            (r"MuJoCo rejects the model: XML parse error",)),
        Bad("unclosed-tag", unclosed, (rf"XML_ERROR_MISMATCHED_ELEMENT.*Line number="
                                       rf"{ee_line}\b.*"
                                       r"name=site",)),
        Bad("mujoco-rejects-attribute", bad_size,
            (r"MuJoCo rejects the model: XML Error: bad format in attribute 'size'",
             rf"Element 'geom', line {line_of(bad_size, 'abc')}\b", r"Fix: ")),
        Bad("unknown-element", edit(v, '<site name="base_site"/>', '<sight name="base_site"/>'),
            (r"unrecognized element Element 'sight', line 14\b",)),
        Bad("include-missing", edit(v, "  <worldbody>", '  <include file="missing.xml"/>\n'
                                    "  <worldbody>"),
            (r"Error opening file 'missing\.xml' Element 'include', line 9\b",)),
        # ------------------------------------------------ kinematic tree
        Bad("no-free-joint", edit(v, '      <freejoint name="base_free"/>\n', ""),
            (r"robot\.xml: root joint: the root body has no free joint.*give it <freejoint/>",
             r"Fix: .*<freejoint/>")),
        Bad("hinge-root", edit(v, '<freejoint name="base_free"/>',
                               '<joint name="base_hinge" type="hinge" axis="0 0 1"/>'),
            (r"root joint: the root body has no free joint",)),
        Bad("ball-joint", edit(v, JOINT2, '<joint name="joint2" type="ball"/>'),
            (rf"joint 'joint2' \(line {line_of(v, JOINT2)}\): is a ball joint.*three hinges",
             r"Fix: replace a ball joint by three hinges")),
        Bad("nested-free-joint", nested_free,
            (r"MuJoCo rejects the model: .*free joint can only be used on top level.*'link1'.*"
             rf"line {link1}\b",)),
        Bad("two-joints-in-a-body", edit(v, JOINT2, JOINT2 + '\n          <joint name="joint2b" '
                                         'axis="0 1 0"/>'),
            (rf"body 'link2' \(line {link2}\): has 2 joints; at most one joint per body",)),
        Bad("second-free-body", debris,
            (rf"body 'debris' \(line {line_of(debris, 'debris')}\): is not part of the base's "
             r"kinematic tree", r"goes in its own MJCF file, named by the scenario's "
             r"\[\[target\]\] model")),
        Bad("second-static-tree", post,
            (rf"body 'post' \(line {line_of(post, 'post')}\): is not part of the base's "
             r"kinematic tree",)),
        Bad("closed-chain", eq,
            (rf"equality constraint \(line {line_of(eq, '<equality>')}\): the model has 1 "
             r"equality constraint", r"Fix: remove the <equality> section")),
        Bad("armature", edit(v, JOINT2, JOINT2.replace("/>", ' armature="0.1"/>')),
            (rf"joint 'joint2' \(line {line_of(v, JOINT2)}\): has armature=0\.1; MuJoCo adds it "
             r"to the mass matrix",)),
        # ------------------------------------------------ gravity and option
        Bad("gravity", edit(v, 'gravity="0 0 0"', 'gravity="0 0 -9.81"'),
            (r"option/gravity \(line 3\): gravity is '0 0 -9\.81' \[m/s\^2\]",
             r'Fix: set <option gravity="0 0 0"/>')),
        Bad("gravity-default", edit(v, 'gravity="0 0 0" ', ""),
            (r"option/gravity \(line 3\): gravity is '0 0 -9\.81'",)),
        # no <option> at all: MuJoCo's default gravity; the message has no line to give
        Bad("no-option", edit(v, '  <option gravity="0 0 0" integrator="RK4" '
                              'timestep="0.001"/>\n', ""),
            (r"option/gravity: gravity is '0 0 -9\.81'",)),
        Bad("negative-timestep", edit(v, 'timestep="0.001"', 'timestep="-0.001"'),
            (r"timestep",), absent=("[duration]",)),
        *(Bad(i, edit(v, old, new), (r"robot\.xml", r"(?i)(nan|inf|finite)"))
          for i, old, new in nonfinite),
        # ------------------------------------------------ contacts
        Bad("world-contact", floor,
            (rf"geom 'floor' \(line {line_of(floor, 'floor')}\): can collide with geom "
             r"'link2_geom' \(a world geom\)", r"or opt in to contacts")),
        Bad("link-contact", links,
            (rf"geom 'base_geom' \(line {line_of(links, BASE_GEOM)}\): can collide with geom "
             r"'link2_geom'; contacts are external",
             r'Fix: set contype="0" conaffinity="0" on every geom')),
        # no class on the geoms: MuJoCo's default masks collide
        Bad("link-contact-default-masks", no_class,
            (rf"geom 'base_geom' \(line {line_of(no_class, 'base_geom')}\): can collide with "
             r"geom 'link2_geom'; contacts are external",)),
        # an unnamed geom: its index and its line
        Bad("link-contact-unnamed-geom", unnamed,
            (rf"geom '#0' \(line {line_of(unnamed, BOX)}\): can collide with geom "
             r"'link2_geom'",)),
        Bad("contact-pair", pair,
            (rf"contact/pair \(line {line_of(pair, '<pair')}\): explicit contact pairs",)),
        # ------------------------------------------------ mass properties
        Bad("zero-mass", edit(v, 'mass="5"', 'mass="0"'), (mass_error,)),
        Bad("negative-mass", edit(v, 'mass="5"', 'mass="-5"'), (mass_error,)),
        Bad("negative-inertia", edit(v, 'diaginertia="0.00625 0.42 0.42"',
                                     'diaginertia="-0.00625 0.42 0.42"'),
            (r"mass and inertia of moving bodies must be larger than mjMINVAL .*'link2'",)),
        Bad("triangle-inequality", edit(v, 'diaginertia="0.00625 0.42 0.42"',
                                        'diaginertia="0.01 0.01 0.42"'),
            (rf"body 'link2' <inertial> \(line {link2 + 2}\): MuJoCo rejects the model: Error: "
             r"inertia must satisfy A \+ B >= C.*'link2'.*"
             rf"line {link2}\b",)),
        Bad("compiler-balanceinertia", balance,
            (rf"body 'link2' <inertial> \(line {link2 + 2}\): MuJoCo and "
             r"Pinocchio disagree on its inertia: MuJoCo \[0\.20875 0 0; 0 0\.20875 0; 0 0 "
             r"0\.20875\], Pinocchio \[0\.00625 0 0; 0 0\.2 0; 0 0 0\.42\]",
             r'The cause is <compiler balanceinertia="true"> \(line 2\)',
             r"Without it MuJoCo refuses the file: Error: inertia must satisfy A \+ B >= C",
             r"Fix: remove balanceinertia from <compiler>"), mujoco_compiles=True),
        Bad("compiler-settotalmass", edit(v, COMPILER, COMPILER.replace("/>", ' settotalmass='
                                                                          '"200"/>')),
            (r"body 'base' <inertial> \(line 12\): MuJoCo and Pinocchio disagree on its mass: "
             r"MuJoCo 173\.913043478260\d+, Pinocchio 100 ",
             r'The cause is <compiler settotalmass="200"> \(line 2\)',
             r"Fix: remove settotalmass from <compiler>"), mujoco_compiles=True),
        Bad("compiler-inertiafromgeom", edit(v, COMPILER, COMPILER.replace(
            "/>", ' inertiafromgeom="true"/>')),
            (r"body 'base' <inertial> \(line 12\): MuJoCo and Pinocchio disagree on its mass: "
             r"MuJoCo 500, Pinocchio 0 ", r'The file sets <compiler inertiafromgeom="true">'),
            mujoco_compiles=True),
        Bad("body-without-inertial", no_inertial,
            (rf"body 'link2' \(line {link2}\): MuJoCo and Pinocchio disagree on its mass: "
             r"MuJoCo 5\.29463\d+, Pinocchio 0 ", r"Fix: give every body an explicit <inertial"),
            mujoco_compiles=True),
        Bad("massless-welded-body", massless,
            (rf"body 'tool' \(line {line_of(massless, 'tool')}\): mass is 0 \[kg\]; every body "
             r"must have positive mass", r"Fix: give it an <inertial mass=\.\.\.> > 0"),
            mujoco_compiles=True),
        # ------------------------------------------------ end-effector site
        # the CLI names the scenario's ee_site key (default "ee") and the model file
        Bad("ee-site-renamed", edit(v, '<site name="ee"', '<site name="tip"'),
            (r"the end-effector site does not exist; available sites: base_site, tip\.",),
            loader=(r"site 'ee': the end-effector site does not exist; available sites: "
                    r"base_site, tip\.",),
            cli=(r"s\.toml: \[ee_site\] names site 'ee', which .*robot\.xml does not have",),
            cli_file="s.toml"),
        Bad("ee-site-not-in-model", v, (r"available sites: base_site, ee\.", r"Fix: "),
            loader=(r"site 'tool': .*available sites: base_site, ee\.",),
            cli=(r"s\.toml: \[ee_site \(line \d+\)\] names site 'tool', which .*robot\.xml "
                 r"does not have: the end-effector site does not exist; available sites: "
                 r"base_site, ee\.",), cli_file="s.toml", ee_site="tool"),
        Bad("no-sites-at-all", no_sites,
            (r"the end-effector site does not exist; available sites: \(none\)\.",),
            loader=(r"site 'ee': .*available sites: \(none\)\.",),
            cli=(r"s\.toml: \[ee_site\] names site 'ee'",), cli_file="s.toml"),
        # ------------------------------------------------ actuators
        # position servos (what most MuJoCo Menagerie arms use) ran and failed only at
        # tracking_error 1.405 m before this refusal (issue 12)
        Bad("position-actuator", edit(v, V2, '<position name="joint2_pos" joint="joint2" '
                                      'kp="50"/>'),
            (rf"actuator 'joint2_pos' <position> \(line {line_of(v, V2)}\): is a position "
             r"servo \(kp = 50: force = kp \(ctrl - q\) - kv qdot\); the harness drives only "
             r"<velocity> servos", r"Fix: replace it by <velocity joint=\.\.\. kv=\.\.\.>"),
            mujoco_compiles=True),
        Bad("position-actuator-unnamed", edit(v, V2, '<position joint="joint2" kp="50" '
                                              'kv="5"/>'),
            (rf"actuator '#1' <position> \(line {line_of(v, V2)}\): is a position servo",),
            mujoco_compiles=True),
        Bad("intvelocity-actuator", edit(v, V2, '<intvelocity name="iv" joint="joint2" kp="50" '
                                         'actrange="-1 1"/>'),
            (r"actuator 'iv' <intvelocity> \(line \d+\): is an actuator with internal dynamics "
             r"\(mjDYN_INTEGRATOR",), mujoco_compiles=True),
        Bad("damper-actuator", edit(v, V2, V2 + '\n    <damper name="d" joint="joint2" kv="3" '
                                    'ctrlrange="0 1"/>'),
            (r"actuator 'd' <damper> \(line \d+\): is an actuator with gain mjGAIN_AFFINE",),
            mujoco_compiles=True),
        Bad("second-velocity-servo", edit(v, V2, V2 + '\n    <velocity name="again" '
                                          'joint="joint2" kv="3"/>'),
            (r"actuator 'again' <velocity> \(line \d+\): is a second velocity servo on joint "
             r"'joint2' \(first: actuator 'joint2_vel'",), mujoco_compiles=True),
        Bad("velocity-servo-gear", edit(v, V2, V2.replace("/>", ' gear="2"/>')),
            (r"actuator 'joint2_vel' <velocity> \(line \d+\): has gear 2",),
            mujoco_compiles=True),
        Bad("actuator-on-the-base", edit(v, V2, V2 + '\n    <motor name="push" '
                                         'joint="base_free"/>'),
            (r"actuator 'push' <motor> \(line \d+\): acts on the base's free joint",),
            mujoco_compiles=True),
        Bad("joint-without-actuator",
            edit(v, '    <velocity name="joint2_vel" joint="joint2" kv="13"/>\n', ""),
            (r"s\.toml: \[model\] joints \['joint2'\] have no actuator", r"Fix: add <velocity"),
            cli_file="s.toml", routes=("cli",),
            why="the loader accepts unactuated joints (actuator_of_joint -1, see "
            "test_branched_model_loads_consistently); the scenario setup refuses them"),
        Bad("elastic-without-stiffness", _elastic(v, stiffness=None),
            (r"joint 'joint2' \(line \d+\): is in class 'elastic' with stiffness 0",
             r'Fix: give it stiffness="k"'), mujoco_compiles=True),
        Bad("elastic-with-actuator", _elastic(v, keep_servo=True),
            (r"joint 'joint2' \(line \d+\): is in class 'elastic' but an actuator drives it",
             r"Fix: remove the actuator, or take the joint out of the class"),
            mujoco_compiles=True),
        Bad("elastic-slide", _elastic(v, kind="slide"),
            (r"joint 'joint2' \(line \d+\): is in class 'elastic' but is not a hinge",),
            mujoco_compiles=True),
        Bad("spring-joint-not-marked-elastic",
            edit(edit(v, '    <velocity name="joint2_vel" joint="joint2" kv="13"/>\n', ""),
                 JOINT2, JOINT2.replace("/>", ' stiffness="50" damping="0.1"/>')),
            (r"s\.toml: \[model\] joints \['joint2'\] have no actuator",
             r'only a passive spring joint of the default class "elastic" may have none'),
            cli_file="s.toml", routes=("cli",),
            why="stiffness alone does not make a joint elastic: the loader accepts it, the "
            "scenario setup refuses an unactuated joint that is not marked elastic"),
    ]


def _elastic(v: str, stiffness: str | None = "50", keep_servo: bool = False,
             kind: str = "hinge") -> str:
    """VALID_MJCF with joint2 in the default class "elastic" (a passive spring joint)."""
    out = edit(v, "    </default>\n  </default>", '    </default>\n    <default class="elastic">'
               '\n      <joint damping="0.1"/>\n    </default>\n  </default>')
    spring = f' stiffness="{stiffness}"' if stiffness else ""
    out = edit(out, JOINT2, f'<joint name="joint2" class="elastic" type="{kind}" axis="0 0 1" '
               f'range="-2.5 2.5"{spring}/>')
    if not keep_servo:
        out = edit(out, '    <velocity name="joint2_vel" joint="joint2" kv="13"/>\n', "")
    return out


CASES = _cases()


def _params(route: str) -> list:
    return [pytest.param(c, id=c.id) for c in CASES if route in c.routes]


def _write(root, case: Bad):
    path = root / "robot.xml"
    if case.mjcf == DIR:
        path.mkdir()
    elif case.mjcf is not None:
        path.write_bytes(case.mjcf.encode() if isinstance(case.mjcf, str) else case.mjcf)
    return path


def test_every_case_runs_through_both_routes_or_says_why():
    assert len({c.id for c in CASES}) == len(CASES)
    for c in CASES:
        assert set(c.routes) <= {"loader", "cli"} and c.routes
        assert (len(c.routes) == 2) == (not c.why), c.id


def test_the_valid_inputs_run(case):
    """The base of every edit runs and passes: a refusal is due to the edit."""
    p, out = case.run(VALID_MJCF, scenario())
    assert p.returncode == 0, p.stderr
    assert sorted(x.name for x in out.iterdir()) == sorted([SUMMARY, "recording.rrd",
                                                            "timeseries.parquet"])
    assert json.loads((out / SUMMARY).read_text())["status"] == "completed"


@pytest.mark.parametrize("bad", _params("loader"))
def test_loader_refuses(tmp_path, bad):
    path = _write(tmp_path, bad)
    if bad.mujoco_compiles:
        mujoco.MjModel.from_xml_path(str(path))
    kwargs = {"ee_site": bad.ee_site} if bad.ee_site else {}
    err = assert_load_refused(path, *bad.patterns, *bad.loader, **kwargs)
    assert not any(a in str(err) for a in bad.absent), str(err)


@pytest.mark.parametrize("bad", _params("cli"))
def test_cli_refuses_before_running(case, bad):
    _write(case.root, bad)
    top = f'ee_site = "{bad.ee_site}"' if bad.ee_site else ""
    p, out = case.run(None, scenario(top=top))
    msg = assert_refused(p, *bad.patterns, *bad.cli)
    assert msg.startswith(f"freefloat: error: {case.root / bad.cli_file}: "), msg
    assert not any(a in msg for a in bad.absent), msg
    assert not out.exists()  # refused before the output directory is made
