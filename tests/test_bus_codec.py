"""bus.codec: deterministic round trip of every message, and every rejection names the topic and field."""

import math

import msgspec
import numpy as np
import pytest

from bus import messages as m
from bus.codec import DecodeError, EncodeError, decode, encode, to_builtins


def sample(tp, rng):
    """A valid message of type `tp` with seeded random content (lengths taken from the schema)."""
    body = m.json_schema(tp)["$defs"][tp.__name__]
    kwargs = {}
    for name, prop in body["properties"].items():
        if name == "header":
            continue
        kwargs[name] = _value(name, prop, rng)
    return tp(**kwargs)


def _value(name, prop, rng):
    if "enum" in prop:
        return prop["enum"][rng.integers(len(prop["enum"]))]
    t = prop.get("type")
    if t == "array":
        n = prop.get("minItems", 12)
        return [_value(name, prop.get("items", {"type": "number"}), rng) for _ in range(n)]
    if t == "number":
        lo, hi = prop.get("minimum", -1e3), prop.get("maximum", 1e3)
        return float(rng.uniform(lo, hi))
    if t == "integer":
        return int(rng.integers(0, 2**40))
    if t == "boolean":
        return bool(rng.integers(2))
    if t == "string":
        return f"{name}-{rng.integers(100)}"
    if t == "object":
        return {"robot/sensors": int(rng.integers(0, 10**9)), "mocap/pose": int(rng.integers(0, 10**9))}
    raise AssertionError(prop)


@pytest.mark.parametrize("suffix", list(m.TOPICS))
def test_round_trip_is_exact_and_deterministic(suffix):
    tp = m.TOPICS[suffix]
    rng = np.random.default_rng(7)
    msg = sample(tp, rng)
    msg.header = m.Header(seq=5, stamp_ns=123_456_789, source="plant")
    data = encode(msg)
    back = decode(tp, data, suffix)
    assert back == msg
    assert encode(back) == data  # same message -> same bytes
    # dict order must not matter for the bytes
    if tp is m.ControllerTelemetry:
        msg.input_age_ns = dict(reversed(list(msg.input_age_ns.items())))
        assert encode(msg) == data


def test_numpy_values_encode_like_lists():
    q = np.linspace(-1, 1, 8)
    a = m.RobotSensors(tick=np.int64(3), sample_ns=10, quaternion=np.array([0, 0, 0, 1.0]), q=q)
    b = m.RobotSensors(tick=3, sample_ns=10, quaternion=[0.0, 0.0, 0.0, 1.0], q=q.tolist())
    assert encode(a) == encode(b)
    assert decode(m.RobotSensors, encode(a)).q == q.tolist()


def _truth():
    return sample(m.Truth, np.random.default_rng(1))


@pytest.mark.parametrize("bad, path", [(math.nan, "$.q[3]"), (math.inf, "$.q[3]"), (-math.inf, "$.q[3]")])
def test_encode_refuses_non_finite_naming_the_field(bad, path):
    t = _truth()
    t.q[3] = bad
    with pytest.raises(EncodeError) as exc:
        encode(t)
    assert exc.value.field == path and "non-finite" in str(exc.value)


def test_encode_refuses_non_finite_in_nested_numpy():
    t = _truth()
    lp = np.zeros((9, 3))
    lp[4, 2] = np.nan
    t.link_position = lp
    with pytest.raises(EncodeError) as exc:
        encode(t)
    assert exc.value.field == "$.link_position[4][2]"


def test_encode_string_containing_null_is_fine():
    e = m.OpsEvent(kind="info", text="null null")
    assert decode(m.OpsEvent, encode(e)).text == "null null"


def test_encode_checks_lengths_and_ranges():
    t = _truth()
    t.quaternion = [0.0, 0.0, 1.0]
    with pytest.raises(EncodeError) as exc:
        encode(t)
    assert exc.value.field == "$.quaternion" and "length" in str(exc.value)
    d = sample(m.DriverCommand, np.random.default_rng(0))
    d.thruster_command[2] = 100.5
    with pytest.raises(EncodeError) as exc:
        encode(d)
    assert exc.value.field == "$.thruster_command[2]"
    assert encode(d, check=False)  # the check can be skipped where the caller has validated


def _good():
    return encode(_truth())


def _swap(data, old, new):
    assert old in data
    return data.replace(old, new, 1)


@pytest.mark.parametrize(
    "mutate, field, words",
    [
        (lambda d: d[:-5], "", "truncated"),
        (lambda d: b"not json", "", "malformed"),
        (lambda d: _swap(d, b'"tick":', b'"tick":"7","x":'), "$.tick", "expected `int`"),
        (lambda d: _swap(d, b'"quaternion":[', b'"quaternion":[1.0,'), "$.quaternion", "length"),
        (lambda d: _swap(d, b'"v":[', b'"v":[null,'), "$.v", ""),
        (lambda d: _swap(d, b'"position":[', b'"position":["a",'), "$.position", ""),
        (lambda d: _swap(d, b'"q":[', b'"q":[1e999,'), "$.q", "out of range"),
        (lambda d: _swap(d, b'"q":[', b'"q":[NaN,'), "", "malformed"),
        (lambda d: _swap(d, b'"v":1}', b'"v":2}'), "$.header.v", "schema version"),
        (lambda d: _swap(d, b'"tick":', b'"extra":1,"tick":'), "$.extra", "unknown field"),
        (lambda d: _swap(d, b'"position":', b'"positio":'), "$.positio", "unknown field"),
    ],
)
def test_decode_rejections_name_topic_and_field(mutate, field, words):
    payload = mutate(_good())
    with pytest.raises(DecodeError) as exc:
        decode(m.Truth, payload, "aiauv/r1/plant/truth")
    err = exc.value
    assert err.topic == "aiauv/r1/plant/truth" and str(err).startswith("aiauv/r1/plant/truth: ")
    assert err.field.startswith(field)
    assert words.lower() in str(err).lower()


def test_decode_null_names_the_element_and_says_why():
    payload = _swap(_good(), b'"omega":[', b'"omega":[null,')
    with pytest.raises(DecodeError) as exc:
        decode(m.Truth, payload, "plant/truth")
    assert exc.value.field == "$.omega[0]" and "non-finite" in str(exc.value)


def test_decode_missing_field_and_wrong_type():
    with pytest.raises(DecodeError) as exc:
        decode(m.ClockTick, b'{"tick": 1}', "clock")
    assert exc.value.field == "$.sim_ns" and "missing" in exc.value.reason
    with pytest.raises(DecodeError) as exc:
        decode(m.ClockTick, b'{"tick": 1.5, "sim_ns": 3}', "clock")
    assert exc.value.field == "$.tick" and "int" in exc.value.reason
    with pytest.raises(DecodeError) as exc:
        decode(m.ClockTick, b'{"tick": -1, "sim_ns": 3}', "clock")
    assert exc.value.field == "$.tick"
    with pytest.raises(DecodeError) as exc:
        decode(
            m.MocapPose,
            encode(sample(m.MocapPose, np.random.default_rng(2))).replace(b'"reason":"', b'"reason":"lost'),
            "mocap/pose",
        )
    assert exc.value.field == "$.reason"
    with pytest.raises(DecodeError):
        decode(m.ClockTick, None, "clock")


def test_to_builtins_matches_json():
    t = _truth()
    assert msgspec.json.decode(encode(t)) == to_builtins(t)
