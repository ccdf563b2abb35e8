"""SO(3) and unit quaternions: the one module the vehicle, the plant, the mocap bridge, the controller and ops
share (numpy and scipy only).

Quaternions are [x, y, z, w] = the thesis's p = [eps; eta] (2.5), body -> inertial (Pinocchio's order).
Euler angles are the zyx convention of Fossen (roll phi, pitch theta, yaw psi), R = Rz(psi) Ry(theta) Rx(phi),
as in (2.10). Rotation vectors are angle * axis [rad].

Small arrays are worked on as Python floats, which is cheaper than numpy calls on 3- and 4-vectors. The
tuple functions (`qmul`, `qexp`, `qlog`, `qslerp`, `norm3`, `norm4`) take and return float tuples and are
the same operation for operation as their numpy formulations, so results are bit-identical to those; the
one exception is a vector norm, where numpy's dot product fuses multiply and add, so `norm3`/`norm4` keep
that dot on a preallocated buffer (one ~0.3 µs call) and `qlog` uses numpy's own arctan2. These share
module-level buffers: call them from one thread at a time. Their array twins are `quat_multiply`,
`quat_exp`, `quat_log`, `slerp`.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence

import numpy as np

_add_reduce = np.add.reduce


def is_finite(a: np.ndarray) -> bool:
    """True when no entry of the float array a is NaN or inf (its sum is then finite; one C call, ~2x
    cheaper than np.isfinite(a).all() on the tick's small arrays)."""
    return math.isfinite(_add_reduce(a, None))


def skew(a: np.ndarray) -> np.ndarray:
    """S(a) of Definition A.1: skew(a) @ b == cross(a, b)."""
    x, y, z = a.tolist() if isinstance(a, np.ndarray) else a
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def quat_to_matrix(p: np.ndarray) -> np.ndarray:
    """Rotation matrix R_B^I(p) of a unit quaternion [x, y, z, w] (normalised here)."""
    x, y, z, w = p.tolist() if isinstance(p, np.ndarray) else (float(c) for c in p)
    n = 1.0 / math.sqrt(x * x + y * y + z * z + w * w)  # Python floats: ~4x cheaper than numpy here
    x, y, z, w = x * n, y * n, z * n, w * n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion [x, y, z, w] with w >= 0 of a rotation matrix (Shepperd's method)."""
    t = R[0, 0] + R[1, 1] + R[2, 2]
    if t > 0.0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = np.array([(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s])
    else:
        i = int(np.argmax([R[0, 0], R[1, 1], R[2, 2]]))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + R[i, i] - R[j, j] - R[k, k], 1e-300))
        q = np.empty(4)
        q[i] = 0.25 * s
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
        q[3] = (R[k, j] - R[j, k]) / s
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def exp3(w: np.ndarray) -> np.ndarray:
    """Exp: rotation vector -> rotation matrix (Rodrigues), on Python floats."""
    x, y, z = w.tolist() if isinstance(w, np.ndarray) else w
    t2 = x * x + y * y + z * z
    if t2 < 1e-16:
        a, b = 1.0, 0.5  # I + K + K^2 / 2
    else:
        th = math.sqrt(t2)
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / t2
    # I + a K + b K^2, K^2 = w w^T - |w|^2 I
    return np.array(
        [
            [1.0 + b * (x * x - t2), b * x * y - a * z, b * x * z + a * y],
            [b * x * y + a * z, 1.0 + b * (y * y - t2), b * y * z - a * x],
            [b * x * z - a * y, b * y * z + a * x, 1.0 + b * (z * z - t2)],
        ]
    )


def log3(R: np.ndarray) -> np.ndarray:
    """Log: rotation matrix -> rotation vector (angle in [0, pi]), robust near 0 and pi."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist() if isinstance(R, np.ndarray) else R
    c = max(-1.0, min(1.0, 0.5 * (r00 + r11 + r22 - 1.0)))
    th = math.acos(c)
    v = np.array([r21 - r12, r02 - r20, r10 - r01])
    if th < 1e-6:
        return 0.5 * v
    if th > math.pi - 1e-4:
        # near pi: axis from the symmetric part (sin(th) ~ 0 makes v unreliable)
        B = 0.5 * (R + R.T) - c * np.eye(3)
        i = int(np.argmax(np.diag(B)))
        axis = B[:, i] / math.sqrt(max(B[i, i], 1e-300))
        if axis @ v < 0:
            axis = -axis
        return th * axis
    return (th / (2.0 * math.sin(th))) * v


def quat_exp_step(p: np.ndarray, w: np.ndarray) -> np.ndarray:
    """p (x) Exp(w): rotate quaternion p by the body-frame rotation vector w, renormalised."""
    a, b, c = w.tolist() if isinstance(w, np.ndarray) else w
    th = math.sqrt(a * a + b * b + c * c)
    if th < 1e-12:
        x2, y2, z2, w2 = 0.5 * a, 0.5 * b, 0.5 * c, 1.0
    else:
        s = math.sin(0.5 * th) / th
        x2, y2, z2, w2 = s * a, s * b, s * c, math.cos(0.5 * th)
    x1, y1, z1, w1 = p.tolist() if isinstance(p, np.ndarray) else p
    ox = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
    oy = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
    oz = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
    ow = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    n = 1.0 / math.sqrt(ox * ox + oy * oy + oz * oz + ow * ow)
    return np.array([ox * n, oy * n, oz * n, ow * n])


def quat_log_error(p: np.ndarray, p_meas: np.ndarray) -> np.ndarray:
    """Log(R(p)^T R(p_meas)) computed on the quaternions (the rotation vector of p^* (x) p_meas, angle in
    [0, pi]); equals log3(quat_to_matrix(p).T @ quat_to_matrix(p_meas)) without the two matrices."""
    x1, y1, z1, w1 = p.tolist() if isinstance(p, np.ndarray) else p
    x2, y2, z2, w2 = p_meas.tolist() if isinstance(p_meas, np.ndarray) else p_meas
    n = 1.0 / math.sqrt((x1 * x1 + y1 * y1 + z1 * z1 + w1 * w1) * (x2 * x2 + y2 * y2 + z2 * z2 + w2 * w2))
    # conj(p) (x) p_meas
    x = (w1 * x2 - x1 * w2 - y1 * z2 + z1 * y2) * n
    y = (w1 * y2 + x1 * z2 - y1 * w2 - z1 * x2) * n
    z = (w1 * z2 - x1 * y2 + y1 * x2 - z1 * w2) * n
    w = (w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2) * n
    if w < 0.0:
        x, y, z, w = -x, -y, -z, -w
    s = math.sqrt(x * x + y * y + z * z)
    k = 2.0 * math.atan2(s, w) / s if s > 1e-12 else 2.0
    return np.array([k * x, k * y, k * z])


def euler_zyx(R: np.ndarray) -> np.ndarray:
    """[phi, theta, psi] of R = Rz(psi) Ry(theta) Rx(phi)."""
    return np.array(
        [
            math.atan2(R[2, 1], R[2, 2]),
            -math.asin(max(-1.0, min(1.0, R[2, 0]))),
            math.atan2(R[1, 0], R[0, 0]),
        ]
    )


def euler_rate_matrix(euler: np.ndarray) -> np.ndarray:
    """T(Theta) = J_{k,o}^{-1} of (2.11): Euler rates = T @ body angular rate. Singular at theta = +-pi/2
    (ValueError there)."""
    sphi, cphi = math.sin(euler[0]), math.cos(euler[0])
    cth, tth = math.cos(euler[1]), math.tan(euler[1])
    if abs(cth) < 1e-9:
        raise ValueError(f"euler: pitch {euler[1]!r} rad is at the Euler-angle singularity (2.11)")
    return np.array([[1.0, sphi * tth, cphi * tth], [0.0, cphi, -sphi], [0.0, sphi / cth, cphi / cth]])


def rotation_zyx(phi: float, theta: float, psi: float) -> np.ndarray:
    """R = Rz(psi) Ry(theta) Rx(phi)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cs, ss = math.cos(psi), math.sin(psi)
    return np.array(
        [
            [cs * ct, cs * st * sf - ss * cf, cs * st * cf + ss * sf],
            [ss * ct, ss * st * sf + cs * cf, ss * st * cf - cs * sf],
            [-st, ct * sf, ct * cf],
        ]
    )


def unit_quat_to_matrix(p: np.ndarray) -> np.ndarray:
    """R_B^I(p) of a quaternion [x, y, z, w] that is unit already (Fossen (2.72); not normalised here)."""
    x, y, z, w = p.tolist() if isinstance(p, np.ndarray) else p  # Python floats: cheaper than numpy scalars
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def cross3(a, b) -> np.ndarray:
    """a x b for 3-vectors (np.cross costs ~20 us per call here, this ~1 us)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def quaternion_from_euler(euler: np.ndarray) -> np.ndarray:
    """[x, y, z, w] of R = Rz(psi) Ry(theta) Rx(phi), euler = [phi, theta, psi] in rad (zyx, Fossen)."""
    cr, sr = math.cos(euler[0] / 2), math.sin(euler[0] / 2)
    cp, sp = math.cos(euler[1] / 2), math.sin(euler[1] / 2)
    cy, sy = math.cos(euler[2] / 2), math.sin(euler[2] / 2)
    return np.array(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
    )


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """quaternion_from_euler with the angles as three arguments [rad]."""
    return quaternion_from_euler(np.array((roll, pitch, yaw)))


def euler_from_quaternion(p: np.ndarray) -> np.ndarray:
    """[phi, theta, psi] (zyx) of a unit quaternion [x, y, z, w]; theta in [-pi/2, pi/2]."""
    x, y, z, w = p
    phi = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    psi = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([phi, theta, psi])


def euler_zyx_of_quaternions(quaternion: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions [x, y, z, w] -> (N, 3) zyx Euler angles [phi, theta, psi] (batched, scipy);
    zero (or NaN) quaternions give NaN angles."""
    from scipy.spatial.transform import Rotation

    quaternion = np.atleast_2d(np.asarray(quaternion, dtype=float))
    bad = ~(np.linalg.norm(quaternion, axis=1) > 1e-9)
    euler = Rotation.from_quat(np.where(bad[:, None], [0.0, 0.0, 0.0, 1.0], quaternion)).as_euler("ZYX")
    euler[bad] = np.nan
    return euler[:, ::-1]


def euler_rate_inverse(euler: np.ndarray) -> np.ndarray:
    """E(Theta) = T(Theta)^-1: omega = E Theta_dot."""
    sphi, cphi = math.sin(euler[0]), math.cos(euler[0])
    sth, cth = math.sin(euler[1]), math.cos(euler[1])
    return np.array([[1.0, 0.0, -sth], [0.0, cphi, cth * sphi], [0.0, -sphi, cth * cphi]])


def euler_rate_inverse_dot(euler: np.ndarray, euler_dot: np.ndarray) -> np.ndarray:
    """d/dt E(Theta) for omega_dot = E Theta_ddot + E_dot Theta_dot."""
    sphi, cphi = math.sin(euler[0]), math.cos(euler[0])
    sth, cth = math.sin(euler[1]), math.cos(euler[1])
    dphi, dth = euler_dot[0], euler_dot[1]
    return np.array(
        [
            [0.0, 0.0, -cth * dth],
            [0.0, -sphi * dphi, -sth * sphi * dth + cth * cphi * dphi],
            [0.0, -cphi * dphi, -sth * cphi * dth - cth * sphi * dphi],
        ]
    )


def quaternion_angle(q1: Sequence[float], q2: Sequence[float]) -> float:
    """The rotation angle [rad] between two unit quaternions [x, y, z, w]: 2 acos |<q1, q2>|."""
    d = abs(float(np.dot(np.asarray(q1, float), np.asarray(q2, float))))
    return 2.0 * math.acos(min(1.0, d))


# --- float-tuple quaternions (the mocap bridge's per-frame work) and their array twins -------------------

_B3, _B4 = np.empty(3), np.empty(4)
_DOT3, _DOT4 = _B3.dot, _B4.dot
_PACK3, _PACK4 = struct.Struct("3d").pack_into, struct.Struct("4d").pack_into  # fill the buffers in one call
_SMALL = 1e-12  # below this rotation angle / vector norm the exp and log use their first-order forms
_SMALL_SQ = 1e-24 * (1.0 - 1e-9)  # squared norms below this are below _SMALL whichever way they are summed


def norm3(x: float, y: float, z: float) -> float:
    """‖(x, y, z)‖ exactly as ``np.linalg.norm`` computes it (module docstring)."""
    if x == 0.0 and y == 0.0 and z == 0.0:
        return 0.0
    _PACK3(_B3, 0, x, y, z)  # type: ignore[arg-type]  # a float64 array is a writable buffer
    return math.sqrt(_DOT3(_B3))


def norm4(x: float, y: float, z: float, w: float) -> float:
    """‖(x, y, z, w)‖ exactly as ``np.linalg.norm`` computes it."""
    _PACK4(_B4, 0, x, y, z, w)  # type: ignore[arg-type]  # a float64 array is a writable buffer
    return math.sqrt(_DOT4(_B4))


def qmul(ax, ay, az, aw, bx, by, bz, bw) -> tuple[float, float, float, float]:
    """Hamilton product (ax, ay, az, aw) ⊗ (bx, by, bz, bw)."""
    return (
        aw * bx + bw * ax + ay * bz - az * by,
        aw * by + bw * ay + az * bx - ax * bz,
        aw * bz + bw * az + ax * by - ay * bx,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def qexp(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """Unit quaternion of the rotation vector (x, y, z)."""
    if x * x + y * y + z * z < _SMALL_SQ:  # first order; the divisor sqrt(1 + angle²/4) is then exactly 1
        return (0.5 * x, 0.5 * y, 0.5 * z, 1.0)
    angle = norm3(x, y, z)
    if angle < _SMALL:
        d = math.sqrt(1.0 + 0.25 * angle * angle)
        return (0.5 * x / d, 0.5 * y / d, 0.5 * z / d, 1.0 / d)
    k = math.sin(0.5 * angle) / angle
    return (k * x, k * y, k * z, math.cos(0.5 * angle))


def qlog(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """Rotation vector of the unit quaternion (x, y, z, w), angle in [0, π]."""
    if not w >= 0.0:
        x, y, z, w = -x, -y, -z, -w
    if x * x + y * y + z * z < _SMALL_SQ:
        return (2.0 * x, 2.0 * y, 2.0 * z)
    s = norm3(x, y, z)
    if s < _SMALL:
        return (2.0 * x, 2.0 * y, 2.0 * z)
    k = 2.0 * float(np.arctan2(s, w)) / s
    return (k * x, k * y, k * z)


def qslerp(q0: tuple, q1: tuple, s: float) -> tuple[float, float, float, float]:
    """Spherical linear interpolation from q0 (s = 0) to q1 (s = 1) along the shorter arc."""
    x0, y0, z0, w0 = q0
    x1, y1, z1, w1 = q1
    d = x0 * x1 + y0 * y1 + z0 * z1 + w0 * w1
    if abs(d) < 1e-9:  # the sign could depend on the summation: numpy's own
        d = float(np.array(q0) @ np.array(q1))
    if d < 0.0:
        x1, y1, z1, w1 = -x1, -y1, -z1, -w1
    lx, ly, lz = qlog(*qmul(-x0, -y0, -z0, w0, x1, y1, z1, w1))
    return qmul(x0, y0, z0, w0, *qexp(s * lx, s * ly, s * lz))


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product a ⊗ b of quaternions [x, y, z, w]."""
    return np.array(qmul(*a, *b))


def quat_exp(rotvec) -> np.ndarray:
    """Unit quaternion of a rotation vector (angle · axis)."""
    return np.array(qexp(*rotvec))


def quat_log(q) -> np.ndarray:
    """Rotation vector of a unit quaternion, angle in [0, π]."""
    return np.array(qlog(*q))


def quat_conj(q) -> np.ndarray:
    return np.array([-q[0], -q[1], -q[2], q[3]])


def slerp(q0, q1, s: float) -> np.ndarray:
    """Spherical linear interpolation from q0 (s = 0) to q1 (s = 1) along the shorter arc."""
    return np.array(qslerp(tuple(q0), tuple(q1), float(s)))
