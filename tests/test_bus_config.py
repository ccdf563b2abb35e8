"""bus.config: strict loading names the key at fault."""

from dataclasses import dataclass

import pytest

from bus.config import ConfigError, field, from_mapping, to_mapping


@dataclass(frozen=True)
class Inner:
    latency_s: float = field(0.01, min=0.0, max=1.0)
    mode: str = field("a", choices=("a", "b"))


@dataclass(frozen=True)
class Outer:
    rate_hz: float = field(100.0, min=1.0)
    gains: tuple[float, ...] = (1.0, 2.0)
    inner: Inner = Inner()
    count: int = 3


def test_round_trip_and_defaults():
    cfg = from_mapping(Outer, {"rate_hz": 50, "gains": [3, 4, 5], "inner": {"latency_s": 0.02}})
    assert cfg.rate_hz == 50.0 and cfg.gains == (3.0, 4.0, 5.0) and cfg.inner.latency_s == 0.02
    assert from_mapping(Outer, to_mapping(cfg)) == cfg


@pytest.mark.parametrize(
    "data, key, words",
    [
        ({"inner": {"latncy_s": 0.1}}, "mocap.inner.latncy_s", "latency_s"),
        ({"rate_hz": "fast"}, "mocap.rate_hz", "number"),
        ({"rate_hz": float("nan")}, "mocap.rate_hz", "finite"),
        ({"rate_hz": 0.5}, "mocap.rate_hz", ">= 1.0"),
        ({"inner": {"mode": "c"}}, "mocap.inner.mode", "one of"),
        ({"count": 2.5}, "mocap.count", "integer"),
        ({"gains": [1, "x"]}, "mocap.gains[1]", "number"),
    ],
)
def test_errors_name_the_key(data, key, words):
    with pytest.raises(ConfigError) as exc:
        from_mapping(Outer, data, "mocap")
    assert exc.value.key == key
    assert words in str(exc.value)


@dataclass(frozen=True)
class WithOptional:
    f_max_n: float | None = field(None, min=0.0)


def test_optional_field_gives_the_specific_error():
    assert from_mapping(WithOptional, {"f_max_n": None}).f_max_n is None
    assert from_mapping(WithOptional, {"f_max_n": 50}).f_max_n == 50.0
    with pytest.raises(ConfigError, match=r"driver.f_max_n: must be >= 0.0"):
        from_mapping(WithOptional, {"f_max_n": -1}, "driver")
