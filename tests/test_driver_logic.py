"""thruster_driver.driver and config: arm/disarm, watchdog, rejection of bad desired, limits, [driver]."""

import numpy as np
import pytest

from bus.config import ConfigError
from thruster_driver.config import DriverConfig
from thruster_driver.driver import Driver

M, NQ = 12, 8


def desired(scale=1.0):
    thrust = scale * np.linspace(-90.0, 90.0, M)
    torque = scale * np.linspace(-20.0, 20.0, NQ)
    ref = np.deg2rad([45, 0, 45, 0, 45, 0, 45, 0])
    return thrust, torque, ref


def test_armed_output_maps_and_limits():
    d = Driver(DriverConfig(armed_on_start=True), M, NQ)
    thrust, torque, ref = desired()
    assert d.accept(0.0, thrust, torque, ref)
    out = d.output(0.0)
    np.testing.assert_allclose(out.thruster_command, np.clip(thrust / 60 * 100, -100, 100))
    np.testing.assert_allclose(out.joint_torque, np.clip(torque, -16, 16))
    np.testing.assert_allclose(out.joint_reference, ref)
    assert out.armed and not out.watchdog and out.desired_age_s == 0.0 and out.event == "rearmed"
    assert np.max(np.abs(out.thruster_command)) == 100.0 and np.max(np.abs(out.joint_torque)) == 16.0


def test_vehicle_limits_and_config_override():
    d = Driver(DriverConfig(armed_on_start=True), 7, NQ, f_max=50.0, torque_limit=10.0)  # 2016-like
    d.accept(0.0, np.full(7, 25.0), np.full(NQ, 12.0), np.zeros(NQ))
    out = d.output(0.0)
    np.testing.assert_allclose(out.thruster_command, 50.0)
    np.testing.assert_allclose(out.joint_torque, 10.0)
    d = Driver(DriverConfig(armed_on_start=True, f_max_n=40.0, torque_limit_nm=5.0), 7, NQ, f_max=50.0)
    d.accept(0.0, np.full(7, 20.0), np.full(NQ, 12.0), np.zeros(NQ))
    out = d.output(0.0)
    np.testing.assert_allclose(out.thruster_command, 50.0)
    np.testing.assert_allclose(out.joint_torque, 5.0)


def test_disarmed_gives_zero_thrust_and_torque():
    d = Driver(DriverConfig(), M, NQ)
    thrust, torque, ref = desired()
    d.accept(0.0, thrust, torque, ref)
    out = d.output(0.0)
    assert not out.armed and not out.watchdog
    assert np.all(out.thruster_command == 0) and np.all(out.joint_torque == 0)
    np.testing.assert_allclose(out.joint_reference, ref)  # references held
    d.arm()
    assert np.any(d.output(0.01).thruster_command != 0)
    d.disarm()
    assert np.all(d.output(0.02).thruster_command == 0)


def test_watchdog_zeroes_thrust_on_stale_desired_and_rearms():
    d = Driver(DriverConfig(armed_on_start=True, watchdog_timeout_s=0.05), M, NQ)
    thrust, torque, ref = desired(0.5)
    first = d.output(0.0)
    assert first.watchdog and np.all(first.thruster_command == 0)  # nothing received yet
    events = []
    for k in range(30):
        t = k * 0.01
        if k < 10 or k >= 20:  # a 100 ms gap in the desired stream
            d.accept(t, thrust, torque, ref)
        out = d.output(t)
        events.append((k, out.watchdog, out.event))
        if out.watchdog:
            assert np.all(out.thruster_command == 0) and np.all(out.joint_torque == 0)
            np.testing.assert_allclose(out.joint_reference, ref)
        else:
            assert np.any(out.thruster_command != 0)
    tripped = [k for k, w, _ in events if w]
    assert tripped == [15, 16, 17, 18, 19]  # last at 90 ms; age > 50 ms from 150 ms; fresh again at 200 ms
    assert [e for _, _, e in events if e] == ["rearmed", "tripped", "rearmed"]
    assert d.watchdog.trips == 1


@pytest.mark.parametrize(
    "bad, word",
    [
        (lambda t, q, r: (np.where(np.arange(M) == 3, np.nan, t), q, r), "thrust[3]"),
        (lambda t, q, r: (t, np.where(np.arange(NQ) == 1, np.inf, q), r), "joint_torque[1]"),
        (lambda t, q, r: (t, q, r[:-1]), "joint_reference: expected 8"),
        (lambda t, q, r: (t[:7], q, r), "thrust: expected 12"),
    ],
)
def test_bad_desired_is_rejected_counted_and_last_good_held(bad, word):
    d = Driver(DriverConfig(armed_on_start=True, watchdog_timeout_s=0.035), M, NQ)
    good = desired(0.5)
    assert d.accept(0.0, *good)
    ref_cmd = d.output(0.0).thruster_command
    for k in range(1, 6):
        assert not d.accept(k * 0.01, *bad(*desired(0.9)))
        out = d.output(k * 0.01)
        if k <= 3:  # held: the last good command, ageing
            np.testing.assert_array_equal(out.thruster_command, ref_cmd)
            assert out.desired_age_s == pytest.approx(k * 0.01)
        else:  # the watchdog still runs on the held command's age
            assert out.watchdog and np.all(out.thruster_command == 0)
    assert d.rejected == 5 and d.accepted == 1 and word in d.last_rejection


def test_config_section():
    assert DriverConfig.from_mapping({}) == DriverConfig()
    cfg = DriverConfig.from_mapping(
        {
            "rate_hz": 50,
            "watchdog_timeout_s": 0.2,
            "f_max_n": 50,
            "torque_limit_nm": 16,
            "armed_on_start": True,
        }
    )
    assert cfg.f_max_n == 50.0 and cfg.armed_on_start is True
    assert DriverConfig.from_mapping(cfg.to_mapping()) == cfg
    for data, key in [
        ({"watchdog_timeout": 1}, "driver.watchdog_timeout"),
        ({"watchdog_timeout_s": 0.0}, "driver.watchdog_timeout_s"),
        ({"f_max_n": -5.0}, "driver.f_max_n"),
        ({"rate_hz": float("nan")}, "driver.rate_hz"),
        ({"armed_on_start": "yes"}, "driver.armed_on_start"),
    ]:
        with pytest.raises(ConfigError) as exc:
            DriverConfig.from_mapping(data)
        assert exc.value.key == key


def test_lists_and_arrays_give_the_same_output():
    """The one-check path (lists of floats, as decoded from the bus) and the detailed one (anything else:
    arrays, ints) accept the same commands and send the same floats."""
    a = Driver(DriverConfig(armed_on_start=True), M, NQ)
    b = Driver(DriverConfig(armed_on_start=True), M, NQ)
    c = Driver(DriverConfig(armed_on_start=True), M, NQ)
    thrust, torque, ref = desired(1.3)
    assert a.accept(0.0, thrust, torque, ref)
    assert b.accept(0.0, thrust.tolist(), torque.tolist(), ref.tolist())
    assert c.accept(0.0, [int(x) for x in thrust], [int(x) for x in torque], [0] * NQ)
    oa, ob = a.output(0.01), b.step(0.01)
    for x, y in zip((oa.thruster_command, oa.joint_torque, oa.joint_reference), ob[:3], strict=True):
        assert x.tolist() == y and all(type(v) is float for v in y)
    assert (oa.watchdog, oa.desired_age_s, oa.event) == ob[3:]
    cmd, tau, reference = c.step(0.01)[:3]
    assert cmd == force_to_command_list([int(x) for x in thrust]) and reference == [0.0] * NQ
    assert all(type(v) is float for v in cmd + tau + reference)


def force_to_command_list(f):
    from thruster_driver.mapping import force_to_command

    return force_to_command(np.asarray(f, dtype=float)).tolist()


@pytest.mark.parametrize(
    "make, text",
    [
        (lambda t, q, r: (t[:3] + [float("nan")] + t[4:], q, r), "thrust[3] is not finite (np.float64(nan))"),
        (
            lambda t, q, r: (t, q[:1] + [-np.inf] + q[2:], r),
            "joint_torque[1] is not finite (np.float64(-inf))",
        ),
        (lambda t, q, r: (t, q, r + [0.0]), "joint_reference: expected 8 values, got shape (9,)"),
        (lambda t, q, r: ([[x] for x in t], q, r), "thrust: expected 12 values, got shape (12, 1)"),
    ],
)
def test_bad_lists_are_rejected_with_the_detailed_reason(make, text):
    d = Driver(DriverConfig(armed_on_start=True), M, NQ)
    thrust, torque, ref = (x.tolist() for x in desired())
    assert d.accept(0.0, thrust, torque, ref)
    held = d.step(0.0)[0]
    assert not d.accept(0.01, *make(thrust, torque, ref))
    assert d.last_rejection == text and d.rejected == 1 and d.step(0.01)[0] == held


def test_bad_limits_are_refused_at_construction():
    with pytest.raises(ValueError, match="f_max"):
        Driver(DriverConfig(), M, NQ, f_max=np.r_[np.full(M - 1, 60.0), 0.0])
    with pytest.raises(ValueError, match="torque limit"):
        Driver(DriverConfig(), M, NQ, torque_limit=-1.0)


def test_a_latched_watchdog_trip_disarms_until_the_operator_arms():
    thrust = np.full(M, 30.0)
    for latch in (True, False):
        d = Driver(DriverConfig(watchdog_timeout_s=0.05), M, NQ, latch=latch)
        assert not d.armed  # the driver starts disarmed
        d.accept(0.0, thrust, np.zeros(NQ), np.zeros(NQ))
        assert np.all(d.output(0.0).thruster_command == 0.0)  # disarmed: zero though fresh
        d.arm()
        assert np.all(d.output(0.01).thruster_command == 50.0)
        out = d.output(0.2)  # 0.2 s without a desired command: the watchdog trips
        assert out.event == "tripped" and np.all(out.thruster_command == 0.0)
        assert d.armed is not latch and d.latched is latch
        d.accept(0.21, thrust, np.zeros(NQ), np.zeros(NQ))
        out = d.output(0.21)  # fresh again: re-armed only without the latch
        assert out.event == "rearmed" and not out.watchdog
        assert np.all(out.thruster_command == (0.0 if latch else 50.0)) and np.all(out.joint_torque == 0.0)
        d.arm()  # the operator re-arms
        assert not d.latched and np.all(d.output(0.22).thruster_command == 50.0)
        d.disarm()  # estop: zero from the next output on
        assert np.all(d.output(0.23).thruster_command == 0.0) and np.all(d.output(0.23).joint_torque == 0.0)
