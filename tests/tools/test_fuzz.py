"""Property tests (hypothesis mutations): no bad input escapes as another exception.

Seeded (``derandomize=True``, no example database), in-process through ``load_model`` and
``prepare(parse_scenario(...))`` on mutations of the tiny robot (``conftest.VALID_MJCF``) and
of shipped scenarios: a structural defect is refused naming it; truncated, byte-flipped,
spliced or random files are refused naming the file, or load; key typos get a suggestion;
wrong types and non-positive durations name the key; a few examples go through the console
script as a subprocess (exit 2, no traceback, nothing written).

Bugs these tests found (regressions):
- NaN / inf in a position, axis, size, range or gain was loaded as if valid;
- any schema key added with a value of another type or sign: the ``qd_max`` and
  ``allow_contacts`` crashes (a non-FreefloatError exception, traceback, exit 1).
"""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import pytest
from conftest import (
    BASE_GEOM,
    JOINT1,
    JOINT2,
    LINK2_GEOM,
    VALID_MJCF,
    assert_refused,
    edit,
    line_of,
    scenario,
    shipped_scenario_text,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from freefloat.controller.errors import FreefloatError
from freefloat.validation.errors import ModelError, ScenarioError
from freefloat.validation.model.loader import load_model
from freefloat.validation.run.prepare import prepare
from freefloat.validation.scenario import _SCHEMA, parse_scenario

PROFILE = settings(derandomize=True, deadline=None, max_examples=60, database=None,
                   suppress_health_check=[HealthCheck.too_slow])
CLI_PROFILE = settings(derandomize=True, deadline=None, max_examples=6, database=None,
                       suppress_health_check=[HealthCheck.too_slow])


# ----------------------------------------------------------------------------- models
_counter = itertools.count()


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("prop")


def _model_file(scratch: Path, data: str | bytes) -> Path:
    p = scratch / f"m{next(_counter)}.xml"
    p.write_bytes(data.encode() if isinstance(data, str) else data)
    return p


finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)
positive = st.floats(min_value=1e-3, max_value=1e3)


@st.composite
def broken_models(draw) -> tuple[str, str]:
    """(MJCF text, pattern its refusal must match): one structural defect of the valid model."""
    v = VALID_MJCF
    kind = draw(st.sampled_from(["free", "ball", "gravity", "world", "links", "mass",
                                 "inertia", "triangle", "equality"]))
    if kind == "free":
        return edit(v, '      <freejoint name="base_free"/>\n', ""), r"no free joint"
    if kind == "ball":
        joint = draw(st.sampled_from([JOINT2, JOINT1]))
        name = re.search(r'name="(\w+)"', joint).group(1)
        return edit(v, joint, f'<joint name="{name}" type="ball"/>'), \
            rf"joint '{name}' .*is a ball joint"
    if kind == "gravity":
        g = draw(st.tuples(finite, finite, finite).filter(lambda g: any(g)))
        return edit(v, 'gravity="0 0 0"', f'gravity="{g[0]!r} {g[1]!r} {g[2]!r}"'), \
            r"option/gravity \(line 3\): gravity is"
    if kind in ("world", "links"):
        # bit masks that MuJoCo's filter lets through: (contype_a & conaffinity_b) or the reverse
        bits = st.integers(0, 7)
        ta, ca, tb, cb = draw(st.tuples(bits, bits, bits, bits).filter(
            lambda x: (x[0] & x[3]) or (x[2] & x[1])))
        a = f'contype="{ta}" conaffinity="{ca}"'
        b = f'contype="{tb}" conaffinity="{cb}"'
        if kind == "world":
            m = edit(edit(v, "<worldbody>", f'<worldbody>\n    <geom name="floor" type="plane" '
                        f'size="5 5 0.1" {a}/>'), LINK2_GEOM, f"{LINK2_GEOM} {b}")
            return m, r"geom '(floor|link2_geom)' .*can collide with geom .*\(a world geom\)"
        m = edit(edit(v, BASE_GEOM, f"{BASE_GEOM} {a}"), LINK2_GEOM, f"{LINK2_GEOM} {b}")
        return m, r"geom '(base_geom|link2_geom)' .*can collide with geom"
    if kind == "mass":
        mass = draw(st.floats(min_value=-1e3, max_value=0.0))
        body = draw(st.sampled_from(['mass="100"', 'mass="10"', 'mass="5"']))
        return edit(v, body, f'mass="{mass!r}"'), r"(?i)mass"
    if kind == "inertia":
        i = draw(st.floats(min_value=-1e3, max_value=0.0))
        return edit(v, 'diaginertia="0.0125 0.84 0.84"', f'diaginertia="{i!r} 0.84 0.84"'), \
            r"(?i)inertia"
    if kind == "triangle":
        a, b = draw(positive), draw(positive)
        c = (a + b) * draw(st.floats(min_value=1.01, max_value=100.0))
        perm = draw(st.permutations([a, b, c]))
        return edit(v, 'diaginertia="10 10 16"', 'diaginertia="{!r} {!r} {!r}"'.format(*perm)), \
            r"A \+ B >= C|triangle"
    body = draw(st.sampled_from(["link1", "link2", "world"]))
    return edit(v, "</actuator>\n", f'</actuator>\n  <equality>\n    <weld body1="base" '
               f'body2="{body}"/>\n  </equality>\n') if body != "world" else \
        edit(v, "</actuator>\n", '</actuator>\n  <equality>\n    <connect body1="link2" '
            'body2="world" anchor="1 0 0"/>\n  </equality>\n'), r"equality constraint"


@PROFILE
@given(case=broken_models())
def test_property_broken_model_is_refused_with_its_defect(scratch, case):
    mjcf, pattern = case
    with pytest.raises(ModelError, match=pattern):
        load_model(_model_file(scratch, mjcf))


@PROFILE
@given(ta=st.integers(0, 3), ca=st.integers(0, 3), tb=st.integers(0, 3), cb=st.integers(0, 3))
def test_property_parent_child_geoms_never_count_as_contacts(scratch, ta, ca, tb, cb):
    """MuJoCo filters parent-child pairs: link1/link2 geoms may have any masks."""
    m = edit(edit(VALID_MJCF, '<geom name="link1_geom" class="visual"',
                f'<geom name="link1_geom" class="visual" contype="{ta}" conaffinity="{ca}"'),
            LINK2_GEOM, f'{LINK2_GEOM} contype="{tb}" conaffinity="{cb}"')
    assert load_model(_model_file(scratch, m)).n == 2


@PROFILE
@given(data=st.data())
def test_property_garbage_model_never_escapes_as_another_exception(scratch, data):
    """Truncated, byte-flipped, spliced or random files: a ModelError or a valid load."""
    raw = bytearray(VALID_MJCF.encode())
    kind = data.draw(st.sampled_from(["truncate", "flip", "splice", "random"]))
    if kind == "truncate":  # strictly before </mujoco>: never a complete document
        raw = raw[:data.draw(st.integers(0, VALID_MJCF.index("</mujoco>")))]
    elif kind == "flip":
        for _ in range(data.draw(st.integers(1, 8))):
            raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    elif kind == "splice":
        i = data.draw(st.integers(0, len(raw)))
        raw[i:i] = data.draw(st.binary(min_size=1, max_size=16))
    else:
        raw = bytearray(data.draw(st.binary(max_size=512)))
    path = _model_file(scratch, bytes(raw))
    try:
        load_model(path)
    except FreefloatError as exc:
        assert str(exc).startswith(str(path)), exc  # the message names the file first
    else:
        assert kind != "truncate" and kind != "random"


_NUMERIC_ATTR = re.compile(r'\b(pos|axis|kv|size|fromto|range)="([^"]*)"')


@PROFILE
@given(data=st.data())
def test_property_non_finite_model_value_is_refused(scratch, data):
    """Regression (see the nan-/inf- cases of test_refusals_model.py): NaN / inf in a position,
    axis, size, range or gain was loaded as if valid."""
    ms = list(_NUMERIC_ATTR.finditer(VALID_MJCF))
    m = data.draw(st.sampled_from(ms))
    vals = m.group(2).split()
    vals[data.draw(st.integers(0, len(vals) - 1))] = data.draw(
        st.sampled_from(["nan", "inf", "-inf"]))
    mjcf = VALID_MJCF[:m.start(2)] + " ".join(vals) + VALID_MJCF[m.end(2):]
    path = _model_file(scratch, mjcf)
    with pytest.raises(ModelError):
        load_model(path)


# ----------------------------------------------------------------------------- scenarios
# Scenario mutations on shipped scenarios (shipped model names resolve from any path).
_SHIPPED_TEXTS = {n: shipped_scenario_text(n) for n in ("planar-1dof-sweep", "planar-2dof-singular",
                                          "seed-momentum")}
_KEY_LINE = re.compile(r"^(\w+)\s*=\s*([^#\n]*?)\s*(#.*)?$", re.M)
_POSITIVE_KEYS = ("duration", "timestep", "segment_duration", "rate")


def _section_of(text: str, pos: int) -> str:
    heads = list(re.finditer(r"^\[(\w+)\]", text[:pos], re.M))
    return heads[-1].group(1) if heads else ""


@PROFILE
@given(name=st.sampled_from(sorted(_SHIPPED_TEXTS)), data=st.data())
def test_property_key_typo_is_refused_with_a_suggestion(scratch, name, data):
    text = _SHIPPED_TEXTS[name]
    m = data.draw(st.sampled_from([m for m in _KEY_LINE.finditer(text)
                                   if _section_of(text, m.start()) != "checks"]))
    key = m.group(1)
    i = data.draw(st.integers(0, len(key) - 1))
    typo = data.draw(st.sampled_from([key[:i] + key[i + 1:], key[:i] + "x" + key[i:],
                                      key[:i] + key[i] * 2 + key[i + 1:]]))
    section = _section_of(text, m.start())
    bad = text[:m.start(1)] + typo + text[m.end(1):]
    with pytest.raises(ScenarioError) as info:
        prepare(parse_scenario(bad, scratch / "s.toml"))
    msg = str(info.value)
    where = f"{section}.{typo}" if section else typo
    assert f"[{where} (line {line_of(text, m.group(0))})] unknown key." in msg, msg
    if len(key) >= 6:  # short keys may have no close match
        assert f"Did you mean {key!r}?" in msg, msg


@PROFILE
@given(name=st.sampled_from(sorted(_SHIPPED_TEXTS)), data=st.data())
def test_property_wrong_type_is_refused_naming_the_key(scratch, name, data):
    text = _SHIPPED_TEXTS[name]
    m = data.draw(st.sampled_from([m for m in _KEY_LINE.finditer(text)
                                   if _section_of(text, m.start()) != "checks"]))
    section, key = _section_of(text, m.start()), m.group(1)
    types = _SCHEMA[section][key][0]
    types = types if isinstance(types, tuple) else (types,)
    wrong = {'"text"': str, "true": bool, "[1.0, 2.0]": list, "{ a = 1 }": dict, "7": int}
    value = data.draw(st.sampled_from([v for v, t in wrong.items() if t not in types
                                       and not (t is int and float in types)]))
    bad = text[:m.start(2)] + value + text[m.end(2):]
    where = f"{section}.{key}" if section else key
    with pytest.raises(ScenarioError, match=rf"\[{re.escape(where)} \(line \d+\)\] must be a"):
        prepare(parse_scenario(bad, scratch / "s.toml"))


@PROFILE
@given(name=st.sampled_from(sorted(_SHIPPED_TEXTS)), data=st.data(),
       value=st.sampled_from(["0", "-1", "-0.001", "-1e300", "nan", "-inf", "inf"]))
def test_property_non_positive_durations_and_rates_are_refused(scratch, name, data, value):
    text = _SHIPPED_TEXTS[name]
    ms = [m for m in _KEY_LINE.finditer(text) if m.group(1) in _POSITIVE_KEYS]
    m = data.draw(st.sampled_from(ms))
    bad = text[:m.start(2)] + value + text[m.end(2):]
    with pytest.raises(ScenarioError, match=rf"\[([a-z]+\.)?{m.group(1)}( \(line \d+\))?\] "
                                            r"must be a positive number"):
        prepare(parse_scenario(bad, scratch / "s.toml"))


@PROFILE
@given(name=st.sampled_from(sorted(_SHIPPED_TEXTS)), data=st.data())
def test_property_truncated_scenario_is_refused_or_valid(scratch, name, data):
    text = _SHIPPED_TEXTS[name]
    cut = data.draw(st.integers(0, len(text) - 1))
    try:
        prepare(parse_scenario(text[:cut], scratch / "s.toml"))
    except FreefloatError as exc:
        assert str(exc).startswith(str(scratch / "s.toml")), exc
    else:  # only a cut after the required tables (in optional keys or checks) can be valid
        assert "[controller]" in text[:cut]


_VALUES = ["0", "-1", "1e300", "nan", "inf", '"x"', "true", "[]", "[1.0]", "[1.0, 2.0, 3.0]",
           '["a"]', "[[1.0]]", "{ a = 1 }", "1", "0.5", "2.0"]


@PROFILE
@given(name=st.sampled_from(sorted(_SHIPPED_TEXTS)), data=st.data())
def test_property_added_key_never_escapes_as_another_exception(scratch, name, data):
    """Any schema key, added (or replaced) with a value of any type or sign: a ScenarioError /
    FreefloatError or a valid setup. (It found the ``qd_max`` and ``allow_contacts``
    crashes.)"""
    text = _SHIPPED_TEXTS[name]
    section = data.draw(st.sampled_from(["", "physics", "initial", "controller"]))
    key = data.draw(st.sampled_from(sorted(k for k, (t, _) in _SCHEMA[section].items()
                                           if t is not dict)))
    value = data.draw(st.sampled_from(_VALUES))
    lines = text.splitlines()
    if section and f"[{section}]" not in lines:
        lines.append(f"[{section}]")
    start = lines.index(f"[{section}]") + 1 if section else 0
    end = next((i for i in range(start, len(lines)) if lines[i].startswith("[")), len(lines))
    body = [ln for ln in lines[start:end] if not re.match(rf"{key}\s*=", ln)]  # replace it
    bad = "\n".join([*lines[:start], f"{key} = {value}", *body, *lines[end:]]) + "\n"
    try:
        prepare(parse_scenario(bad, scratch / "s.toml"))
    except FreefloatError:
        pass


@CLI_PROFILE
@given(data=st.data())
def test_property_broken_inputs_via_the_cli_exit_2_without_traceback(new_case, data):
    mjcf, _ = data.draw(broken_models())
    toml = scenario()
    if data.draw(st.booleans()):  # a broken scenario on a valid model instead
        mjcf = VALID_MJCF
        m = data.draw(st.sampled_from(list(_KEY_LINE.finditer(toml))))
        toml = toml[:m.start(1)] + m.group(1)[:-1] + toml[m.end(1):]
    p, out = new_case().run(mjcf, toml)
    assert_refused(p, r"(robot\.xml|s\.toml)")
    assert not out.exists()
