"""The plant's right-hand side and RKMK4 step as they were at 8d7a9c5, kept as a second path for the tests.

tests/test_speed_equivalence.py compares the current (faster) vehicle.dynamics and Plant.step with these, to
the tolerance docs/performance.md states. The arithmetic is 8d7a9c5's (vehicle/kinematics.py `update`,
vehicle/dynamics.py `link_wrenches` / `terms_pin`, vehicle/hydro.py `drag_wrenches`,
plant_emulator/integrator.py `rk4` / `dexpinv_free_flyer`), written against the Model's constant arrays only.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dposv

NV = 14

_PAIRS = [(0, 1, -1), (0, 2, 1), (1, 2, -1), (1, 0, 1), (2, 0, -1), (2, 1, 1)]
_E3 = np.zeros((3, 9))
for _k, (_i, _j, _sgn) in enumerate([(0, 1, -1), (0, 2, 1), (1, 2, -1), (1, 0, 1), (2, 0, -1), (2, 1, 1)]):
    _E3[(2, 1, 0, 2, 1, 0)[_k], 3 * _i + _j] = _sgn

_ADSTAR = np.zeros((6, 36))
for _r, _c, _off in ((0, 0, 3), (3, 3, 3), (3, 0, 0)):
    for _k, (_i, _j, _sgn) in enumerate(_PAIRS):
        _ADSTAR[_off + (2, 1, 0, 2, 1, 0)[_k], 6 * (_r + _i) + _c + _j] = _sgn


def _skew(p):
    return (p @ _E3).reshape(p.shape[:-1] + (3, 3))


def kinematics(model, pd, xp, vp=None):
    """(R, p, J, nu, a) of the 9 link centres, Pinocchio order (8d7a9c5's vehicle.kinematics.update)."""
    pm = model.pin
    if vp is None:
        pin.computeJointJacobians(pm, pd, xp)
    else:
        pin.computeJointJacobiansTimeVariation(pm, pd, xp, vp)
    H = np.array([pd.oMi[j].homogeneous for j in model.joint_list])
    R = H[:, :3, :3]
    p = H[:, :3, 3] + R[:, :, 0] * model.centre_offset_col
    RT = R.transpose(0, 2, 1)
    X = np.zeros((len(R), 6, 6))
    X[:, :3, :3] = RT
    X[:, 3:, 3:] = RT
    X[:, :3, 3:] = RT @ _skew(-p)
    J = (X @ pd.J) * model.support_b
    if vp is None:
        return R, p, J, None, None
    nu = J @ vp
    accel_world = ((pd.dJ * vp) @ model.support_T).T
    return R, p, J, nu, np.einsum("nij,nj->ni", X, accel_world)


def drag_wrenches(nu_r, c):
    f = -(c.linear + c.quadratic * np.abs(nu_r)) * nu_r
    s = nu_r[:, 1:3, None] + nu_r[:, 5:3:-1, None] * c.strip_x
    cf = (c.strip_w @ (np.abs(s) * s)[..., None])[..., 0]
    f[:, 1::4] += cf[:, 0]
    f[:, 2:5:2] += cf[:, 1]
    return f


def terms(model, pd, xp, vp, current=None, thrust=None):
    """(M, h) in Pinocchio order (8d7a9c5's vehicle.dynamics.terms_pin): M ζ̇ + h = τ (h − B f with thrust)."""
    R, _, J, nu, a = kinematics(model, pd, xp, vp)
    inertia = model.inertia
    n = len(nu)
    f = (inertia @ a[:, :, None] + (nu @ _ADSTAR).reshape(n, 6, 6) @ (inertia @ nu[:, :, None]))[:, :, 0]
    if model.hydro.drag:
        nu_r = nu
        if current is not None:
            nu_r = nu.copy()
            nu_r[:, :3] -= np.einsum("nji,j->ni", R, current)
        f -= drag_wrenches(nu_r, model.drag)
    if model.hydro.restoring:
        f -= (model.restoring_map @ R[:, 2, :, None])[:, :, 0]
    if thrust is not None:
        f -= model.thruster_select @ (model.thruster_wrench * thrust[:, None])
    Jf = J.reshape(-1, NV)
    return Jf.T @ (inertia @ J).reshape(-1, NV), Jf.T @ f.reshape(-1)


def solve(M, b):
    _, x, info = dposv(M, b)
    assert info == 0
    return x


def dexpinv_free_flyer(theta, xi):
    r0, r1, r2, p0, p1, p2 = theta[:6].tolist()
    v0, v1, v2, w0, w1, w2 = xi[:6].tolist()

    def bracket(a0, a1, a2, b0, b1, b2):
        return (
            p1 * a2 - p2 * a1 + r1 * b2 - r2 * b1,
            p2 * a0 - p0 * a2 + r2 * b0 - r0 * b2,
            p0 * a1 - p1 * a0 + r0 * b1 - r1 * b0,
            p1 * b2 - p2 * b1,
            p2 * b0 - p0 * b2,
            p0 * b1 - p1 * b0,
        )

    c1 = bracket(v0, v1, v2, w0, w1, w2)
    c2 = bracket(*c1)
    out = xi.copy()
    out[:6] += [0.5 * a + b / 12.0 for a, b in zip(c1, c2, strict=True)]
    return out


def rk4_step(model, pd, xp, vp, tau, thrust, h, current=None):
    """One RKMK4 step of 8d7a9c5's plant with generalized force tau (14, Pinocchio order) and the thrust held
    constant over the step (the ideal profile): returns (x', v')."""

    def acc(x, v):
        M, hb = terms(model, pd, x, v, current, thrust)
        return solve(M, tau - hb)

    def integrate(x, dx):
        return pin.integrate(model.pin, x, dx)

    a1 = acc(xp, vp)
    v2 = vp + 0.5 * h * a1
    th2 = 0.5 * h * vp
    a2 = acc(integrate(xp, th2), v2)
    k2 = dexpinv_free_flyer(th2, v2)
    v3 = vp + 0.5 * h * a2
    th3 = 0.5 * h * k2
    a3 = acc(integrate(xp, th3), v3)
    k3 = dexpinv_free_flyer(th3, v3)
    v4 = vp + h * a3
    th4 = h * k3
    a4 = acc(integrate(xp, th4), v4)
    k4 = dexpinv_free_flyer(th4, v4)
    x_new = integrate(xp, (h / 6.0) * (vp + 2.0 * (k2 + k3) + k4))
    return x_new, vp + (h / 6.0) * (a1 + 2.0 * (a2 + a3) + a4)
