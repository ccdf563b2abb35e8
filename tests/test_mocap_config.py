"""mocap_bridge.config: the [mocap] section, profiles, and errors that name the key."""

import pytest

from bus.config import ConfigError
from mocap_bridge.config import MocapConfig


def test_defaults_are_the_lab_profile_and_round_trip():
    cfg = MocapConfig()
    assert cfg == MocapConfig.from_mapping({}) == MocapConfig.profile("lab")
    assert cfg.volume_size_m == (10.0, 5.45, 1.35)
    assert cfg.latency_s > 0 and cfg.noise_position_m > 0
    assert MocapConfig.from_mapping(cfg.to_mapping()) == cfg
    assert MocapConfig.from_dict({"rate_hz": 50}).rate_hz == 50.0


def test_ideal_profile_with_override():
    cfg = MocapConfig.from_mapping({"profile": "ideal", "noise_position_m": 0.003})
    assert cfg.latency_s == 0.0 and cfg.jitter_s == 0.0 and cfg.dropout_p_enter == 0.0 and cfg.outlier_p == 0
    assert cfg.noise_orientation_deg == 0.0 and cfg.noise_position_m == 0.003


@pytest.mark.parametrize(
    "data, key",
    [
        ({"latncy_s": 0.01}, "mocap.latncy_s"),
        ({"latency_ms": 10}, "mocap.latency_ms"),
        ({"latency_s": -0.01}, "mocap.latency_s"),
        ({"noise_position_m": float("nan")}, "mocap.noise_position_m"),
        ({"dropout_p_enter": 1.5}, "mocap.dropout_p_enter"),
        ({"jitter_s": 0.02}, "mocap.jitter_s"),  # not below one 10 ms frame
        ({"volume_size_m": [10.0, 0.0, 1.0]}, "mocap.volume_size_m[1]"),
        ({"volume_center_m": [0.0, 0.0]}, "mocap.volume_center_m"),
        ({"profile": "perfect"}, "mocap.profile"),
        ({"rate_hz": "fast"}, "mocap.rate_hz"),
    ],
)
def test_bad_values_name_the_key(data, key):
    with pytest.raises(ConfigError) as exc:
        MocapConfig.from_mapping(data)
    assert exc.value.key == key
