"""Property-based tests (hypothesis, issue 11): every message decoder of bus.codec, the scenario loader and
reader, on random bytes, random JSON and mutated valid inputs. The property: the input is either accepted as a
valid value (which then encodes again) or refused with the documented error (DecodeError, ConfigError) -
never any other exception."""

from __future__ import annotations

import copy
import json
import math
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_bus_codec import sample

from bus import messages as m
from bus.codec import DecodeError, decode, encode, peek_tick
from bus.config import ConfigError
from ops import scenario as sc

TYPES = sorted({tp for tp in m.TOPICS.values()}, key=lambda t: t.__name__)
FUZZ = settings(max_examples=100, deadline=None)

json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.floats(allow_nan=False)
    | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=16) | st.dictionaries(st.text(max_size=8), inner, max_size=6),
    max_leaves=40,
)


def _accepted_or_refused(tp, payload: bytes):
    try:
        msg = decode(tp, payload, "fuzz/topic")
    except DecodeError as exc:
        assert "fuzz/topic" in str(exc)
        return None
    assert isinstance(msg, tp)
    again = decode(tp, encode(msg), "fuzz/topic")  # what was accepted is a message like any other
    assert again == msg
    return msg


def _paths(obj, prefix=()):
    """Every (path) into a JSON object: dict keys and list indices."""
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, (*prefix, i))


def _set(obj, path, value):
    if not path:
        return value
    node = obj
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    return obj


@pytest.mark.parametrize("tp", TYPES, ids=lambda t: t.__name__)
@FUZZ
@given(data=st.binary(max_size=512))
def test_random_bytes(tp, data):
    _accepted_or_refused(tp, data)
    peek_tick(data)


@pytest.mark.parametrize("tp", TYPES, ids=lambda t: t.__name__)
@FUZZ
@given(value=json_values)
def test_random_json(tp, value):
    _accepted_or_refused(tp, json.dumps(value).encode())


@pytest.mark.parametrize("tp", TYPES, ids=lambda t: t.__name__)
@FUZZ
@given(
    seed=st.integers(0, 2**32 - 1),
    pick=st.integers(0, 10**6),
    value=json_values,
    how=st.sampled_from(["replace", "delete", "nan", "huge", "add"]),
)
def test_mutated_valid_messages(tp, seed, pick, value, how):
    msg = sample(tp, np.random.default_rng(seed))
    obj = json.loads(encode(msg))
    paths = [p for p in _paths(obj) if p]
    path = paths[pick % len(paths)]
    if how == "replace":
        obj = _set(obj, path, value)
        text = json.dumps(obj)
    elif how == "delete":
        parent = obj
        for p in path[:-1]:
            parent = parent[p]
        del parent[path[-1]]
        text = json.dumps(obj)
    elif how == "add":
        obj["unexpected_field"] = value
        text = json.dumps(obj)
    else:  # non-finite numbers and huge integers, as a hostile publisher would write them
        obj = _set(obj, path, "__X__")
        text = json.dumps(obj).replace('"__X__"', "NaN" if how == "nan" else str(10**400))
    got = _accepted_or_refused(tp, text.encode())
    if how in ("add", "nan"):
        assert got is None  # unknown fields and non-finite numbers are always refused


SCENARIO_FILES = sorted(sc.SCENARIO_DIR.glob("*.toml"))


@settings(max_examples=100, deadline=None)
@given(
    which=st.integers(0, len(SCENARIO_FILES) - 1),
    pick=st.integers(0, 10**6),
    value=json_values,
    how=st.sampled_from(["replace", "delete"]),
)
def test_mutated_scenarios_are_valid_or_a_config_error(which, pick, value, how):
    raw = tomllib.loads(SCENARIO_FILES[which].read_text())
    raw = copy.deepcopy(raw)
    paths = [p for p in _paths(raw) if p]
    path = paths[pick % len(paths)]
    if how == "replace":
        raw = _set(raw, path, value)
    else:
        parent = raw
        for p in path[:-1]:
            parent = parent[p]
        del parent[path[-1]]
    try:
        s = sc.validate(raw)
    except ConfigError as exc:
        assert str(exc)
        return
    json.dumps(s.resolved(), default=sc._json_default)  # an accepted scenario resolves and writes


@settings(max_examples=100, deadline=None)
@given(text=st.text(max_size=300))
def test_random_scenario_text_is_a_config_error_or_valid(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "f.toml"
    path.write_text(text)
    try:
        sc.validate(sc.read(path), path)
    except ConfigError:
        pass


def test_non_finite_floats_in_scenarios_are_refused():
    raw = tomllib.loads(SCENARIO_FILES[0].read_text())
    raw["scenario"]["duration_s"] = math.inf
    with pytest.raises(ConfigError, match="scenario.duration_s"):
        sc.validate(raw)
