"""Small SO(3) helpers shared by the EKF, SRMTP and the controller tick (numpy only, no Pinocchio).

Quaternions are [x, y, z, w] = the thesis's p = [eps; eta] (2.5), body -> inertial. Euler angles are the
zyx convention of Fossen (roll phi, pitch theta, yaw psi), R = Rz(psi) Ry(theta) Rx(phi), as in (2.10).
"""

from __future__ import annotations

import math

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


def euler_rate_matrix(eul: np.ndarray) -> np.ndarray:
    """T(Theta) = J_{k,o}^{-1} of (2.11): Euler rates = T @ body angular rate (singular at theta = +-pi/2)."""
    phi, th = eul[0], eul[1]
    sp, cp, ct, tt = math.sin(phi), math.cos(phi), math.cos(th), math.tan(th)
    return np.array([[1.0, sp * tt, cp * tt], [0.0, cp, -sp], [0.0, sp / ct, cp / ct]])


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
