"""vehicle.hydro: the per-link drag laws (Table 2.1) against closed forms and physics."""

import numpy as np
import pinocchio as pin

import vehicle
from vehicle.hydro import drag_coefficients, drag_wrenches

OFF = vehicle.Hydro(added_mass=False, drag=False, restoring=False)


def _random_x(rng):
    quat = rng.normal(size=4)
    return vehicle.configuration(rng.normal(size=3), quat / np.linalg.norm(quat), rng.uniform(-1, 1, 8))


def _exact_crossflow(a, b, h):
    """∫_{-h}^{h} |a+bx|(a+bx) dx and ∫ x|a+bx|(a+bx) dx in closed form (reference for the strips)."""
    xs = sorted({-h, h, *([min(max(-a / b, -h), h)] if b else [])})
    i0 = i1 = 0.0
    for lo, hi in zip(xs[:-1], xs[1:], strict=True):
        sgn = np.sign(a + b * (lo + hi) / 2)
        i0 += sgn * (a * a * (hi - lo) + a * b * (hi**2 - lo**2) + b * b * (hi**3 - lo**3) / 3)
        i1 += sgn * (
            a * a * (hi**2 - lo**2) / 2 + 2 * a * b * (hi**3 - lo**3) / 3 + b * b * (hi**4 - lo**4) / 4
        )
    return i0, i1


def test_crossflow_strips_against_closed_form():
    lengths, radii = [1.6], [0.1]
    c = drag_coefficients(lengths, radii, vehicle.Hydro(c_dl=0.0, c_dx=0.0, c_dphi=0.0))
    k = 0.5 * 1000 * 0.5 * 2 * 0.1
    h = 0.8
    # exact while the flow keeps one sign along the link; within 6e-4 of the scale when it changes sign
    for v, r, tol in [(0.3, 0.1, 1e-12), (0.05, 0.4, 6e-4), (0.0, -0.5, 6e-4), (-0.2, 0.9, 6e-4), (0, 0, 0)]:
        f = drag_wrenches(np.array([[0, v, 0, 0, 0, r]]), c)[0]
        i0, i1 = _exact_crossflow(v, r, h)
        scale = k * (r * r * h**3 + v * v * h)
        assert abs(f[1] + k * i0) <= tol * scale + 1e-15
        assert abs(f[5] + k * i1) <= tol * scale * h + 1e-15
        g = drag_wrenches(np.array([[0, 0, v, 0, -r, 0]]), c)[0]  # the same flow in z: w = v, pitch q = -r
        assert abs(g[2] - f[1]) < 1e-15 and abs(g[4] + f[5]) < 1e-15
    assert abs(_exact_crossflow(0.05, 0.4, h)[0]) > 0.01  # the reference is not trivially zero


def test_drag_dissipates_and_acts_on_relative_velocity():
    rng = np.random.default_rng(12)
    model = vehicle.build(vehicle.eelume_2020(), vehicle.Hydro(added_mass=False, restoring=False))
    rigid = vehicle.build(vehicle.eelume_2020(), OFF)
    data, data_r = vehicle.Data(model), vehicle.Data(rigid)
    for _ in range(20):
        x, zeta = _random_x(rng), rng.normal(size=14)
        h_drag = vehicle.bias(model, data, x, zeta) - vehicle.bias(rigid, data_r, x, zeta)
        assert zeta @ h_drag > 0  # drag power −ζᵀh_drag < 0
    # the robot drifting with the water feels no drag: current = its own (inertial) velocity
    x = _random_x(rng)
    R = pin.Quaternion(x[6], x[3], x[4], x[5]).toRotationMatrix()
    v_body = np.array([0.3, -0.2, 0.1])
    zeta = np.r_[v_body, np.zeros(11)]
    h_still = vehicle.bias(model, data, x, zeta, current=R @ v_body)
    assert np.abs(h_still - vehicle.bias(rigid, data_r, x, zeta)).max() < 1e-12
