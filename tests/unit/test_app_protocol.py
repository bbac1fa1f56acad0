import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cartseesaw.app.protocol import (
    MAX_MESSAGE_BYTES,
    SCHEMA,
    ProtocolError,
    parse_message,
    validate_message,
)
from cartseesaw.controllers.registry import controller_names, controller_spec


def test_valid_setpoint_is_returned_as_float():
    assert parse_message('{"type": "setpoint", "r_mm": 50}') == {"type": "setpoint", "r_mm": 50.0}


@pytest.mark.parametrize(
    ("raw", "needle"),
    [
        ("not json", "not JSON"),
        ("[1, 2]", "expected a JSON object"),
        ('{"type": "warp"}', "type: got 'warp'"),
        ('{"r_mm": 1}', "type: got None"),
        ('{"type": "setpoint"}', "setpoint.r_mm: missing"),
        ('{"type": "setpoint", "r_mm": 500}', "setpoint.r_mm: got 500"),
        ('{"type": "setpoint", "r_mm": "5"}', "setpoint.r_mm: got '5'"),
        ('{"type": "setpoint", "r_mm": true}', "setpoint.r_mm: got True"),
        ('{"type": "setpoint", "r_mm": NaN}', "not JSON"),
        ('{"type": "setpoint", "r_mm": 1e999}', "setpoint.r_mm: got inf"),
        ('{"type": "setpoint", "r_mm": 1, "x": 2}', "setpoint: got the unknown field 'x'"),
        ('{"type": "run", "action": "explode"}', "run.action: got 'explode'"),
        ('{"type": "lqr", "q": [1, 2, 3], "r": 1}', "lqr.q: got [1, 2, 3]"),
        ('{"type": "lqr", "q": [1, 2, 3, -4], "r": 1}', "lqr.q"),
        ('{"type": "controller", "name": "../etc"}', "controller.name"),
        ('{"type": "controller", "name": "lqr", "settings": {"q": "x y"}}', "settings.q"),
        ('{"type": "controller", "name": "lqr", "settings": {"q": null}}', "controller.settings.q"),
        ('{"type": "setpoint", "r_mm": ' + "9" * 400 + "}", "setpoint.r_mm"),
    ],
)
def test_bad_messages_name_the_field_and_value(raw, needle):
    with pytest.raises(ProtocolError) as exc:
        parse_message(raw)
    assert needle in str(exc.value)
    assert "\n" not in str(exc.value)


def test_oversized_message_is_refused_unread():
    with pytest.raises(ProtocolError, match="bytes"):
        parse_message("x" * (MAX_MESSAGE_BYTES + 1))


def test_settings_accept_numbers_bools_and_nested_lists():
    msg = validate_message(
        {
            "type": "controller",
            "name": "state-feedback",
            "settings": {"gains": [1, 2.5, -3, 0], "feedforward": True, "q": [[1, 0], [0, 1]]},
        }
    )
    assert msg["settings"]["gains"] == [1, 2.5, -3, 0]


# -- property-based fuzzing over the schema ------------------------------------------------------
json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(min_value=-(10**30), max_value=10**30)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=20),
    lambda children: (
        st.lists(children, max_size=5) | st.dictionaries(st.text(max_size=10), children, max_size=5)
    ),
    max_leaves=20,
)


def _field_value(spec):
    """Values near and far from what a field accepts."""
    good: st.SearchStrategy
    if spec.kind == "number":
        lo = spec.lo if math.isfinite(spec.lo) else -1e6
        hi = spec.hi if math.isfinite(spec.hi) else 1e6
        good = st.floats(min_value=lo, max_value=hi)
    elif spec.kind == "bool":
        good = st.booleans()
    elif spec.kind == "enum":
        good = st.sampled_from(spec.choices)
    elif spec.kind == "name":
        good = st.sampled_from([*controller_names(), "ideal", "pneumatic"])
    elif spec.kind == "numbers":
        good = st.lists(st.floats(min_value=0, max_value=100), min_size=4, max_size=4)
    else:
        keys = sorted({k for n in controller_names() for k in controller_spec(n).settings})
        good = st.dictionaries(st.sampled_from(keys), json_values, max_size=4)
    return st.one_of(good, json_values)


@st.composite
def schema_messages(draw):
    kind = draw(st.sampled_from(sorted(SCHEMA)))
    msg = {"type": kind}
    for name, spec in SCHEMA[kind].items():
        if draw(st.booleans()) or spec.required:
            msg[name] = draw(_field_value(spec))
    if draw(st.integers(0, 9)) == 0:
        msg[draw(st.text(max_size=8))] = draw(json_values)
    return msg


@given(schema_messages())
@settings(max_examples=400, deadline=None)
def test_fuzzed_messages_are_either_valid_or_a_one_line_protocol_error(msg):
    try:
        raw = json.dumps(msg)
    except ValueError:
        return
    try:
        out = parse_message(raw)
    except ProtocolError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    fields = SCHEMA[out["type"]]
    assert set(out) - {"type"} <= set(fields)
    for name, value in out.items():
        if name == "type":
            continue
        spec = fields[name]
        if spec.kind == "number":
            assert math.isfinite(value) and spec.lo <= value <= spec.hi


@given(json_values)
@settings(max_examples=200, deadline=None)
def test_arbitrary_json_never_crashes_the_validator(value):
    try:
        validate_message(value)
    except ProtocolError:
        pass


def test_the_designer_schema_and_the_controller_factory_share_one_range_table():
    from cartseesaw.app.protocol import SCHEMA
    from cartseesaw.controllers.lqr import Q_WEIGHT_MAX, R_WEIGHT_RANGE, design_lqr
    from cartseesaw.errors import ParameterError
    from cartseesaw.params import preset

    assert SCHEMA["lqr"]["q"].hi == Q_WEIGHT_MAX
    assert (SCHEMA["lqr"]["r"].lo, SCHEMA["lqr"]["r"].hi) == R_WEIGHT_RANGE
    rig = preset("paper")
    with pytest.raises(ParameterError, match="r: got 1e-12"):
        design_lqr(rig, [100, 1, 10, 100], 1e-12)
    with pytest.raises(ParameterError, match="at most 1e"):
        design_lqr(rig, [1e300, 1, 10, 100], 1.0)
    design_lqr(rig, [Q_WEIGHT_MAX, 1, 10, 100], R_WEIGHT_RANGE[0])  # the edges are accepted
