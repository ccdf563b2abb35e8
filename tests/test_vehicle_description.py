"""vehicle.description: Tables 2.2, 2.3, 7.1 as data, checked against the thesis's own totals and ρπr²L."""

import math

import numpy as np
import pytest

import vehicle

RHO = 1000.0


def _rho_pi_r2_l(link):
    return RHO * math.pi * link.radius_m**2 * link.length_m


@pytest.mark.parametrize(
    "make, mass, length, radius, m, thrust",
    [(vehicle.eelume_2020, 194.1, 6.15, 0.10, 12, 60.0), (vehicle.eelume_2016, 85.6, 3.37, 0.09, 7, 50.0)],
)
def test_totals_and_thrusters(make, mass, length, radius, m, thrust):
    d = make()
    assert d.total_mass_kg == pytest.approx(mass, abs=1e-9)
    assert d.total_length_m == pytest.approx(length, abs=1e-9)
    assert {link.radius_m for link in d.links} == {radius}
    assert d.n_links == 9 and d.n_joints == 8 and d.n_thrusters == m
    assert all(th.max_thrust_n == thrust for th in d.thrusters)
    assert d.joint_axes == ("z", "y") * 4


@pytest.mark.parametrize("make", [vehicle.eelume_2020, vehicle.eelume_2016, vehicle.eelume_2016_short])
def test_link_masses_are_rho_pi_r2_l(make):
    """The tables are built as m = ρπr²L: the main links (1, 3, 5, 7, 9) within 1 % for Tables 2.2 and 2.3.
    The 8-10 cm joint modules deviate more (2020: 2.6 kg printed vs 2.51 kg, 3.5 %), and Table 7.1 rounds its
    short links to 1.8 %: those are bounded by their own measured deviation, not hidden."""
    d = make()
    err = np.array([(link.mass_kg - _rho_pi_r2_l(link)) / _rho_pi_r2_l(link) for link in d.links])
    main = err[0::2]
    limit_main = 0.01 if d.name != "eelume_2016_short" else 0.018
    assert np.all(np.abs(main) < limit_main), err
    assert np.all(np.abs(err) < 0.035), err


def test_short_links_are_80_percent():
    long, short = vehicle.eelume_2016(), vehicle.eelume_2016_short()
    ratio_l = [s.length_m / lo.length_m for s, lo in zip(short.links, long.links, strict=True)]
    ratio_m = [s.mass_kg / lo.mass_kg for s, lo in zip(short.links, long.links, strict=True)]
    assert np.allclose(ratio_l, 0.8, atol=0.012) and np.allclose(ratio_m, 0.8, atol=0.01)


def test_thruster_layout_2020():
    d = vehicle.eelume_2020()
    links = [th.link for th in d.thrusters]
    assert links == [3] * 4 + [5] * 4 + [7] * 4
    s = 1 / math.sqrt(2)
    assert d.thrusters[0].direction == pytest.approx((s, 0, s))  # (X,Z) tilted 45 deg
    assert d.thrusters[8].direction == pytest.approx((s, 0, -s))  # link 7 starts with (X,-Z)
    for th in d.thrusters:
        assert abs(th.position_m) == pytest.approx(0.3 * d.links[th.link - 1].length_m)


def test_base_link_is_a_parameter():
    assert vehicle.eelume_2020().base_link == 5 and vehicle.eelume_2016().base_link == 1
    assert vehicle.eelume_2020(base_link=1).base_link == 1
    assert vehicle.eelume_2016().with_base(5).base_link == 5
    with pytest.raises(ValueError, match="base_link"):
        vehicle.eelume_2020(base_link=3)
    with pytest.raises(ValueError, match="unknown"):
        vehicle.by_name("eelume_2030")
