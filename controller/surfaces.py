"""Tracking errors and sliding surfaces (thesis (2.8)-(2.12), (3.4)-(3.5), (3.15), (4.35), (6.43), (7.7)).

Layout of every n-vector: [3 base position (inertial) | 3 base orientation | n - 6 joints]; zeta is
[v, omega, qdot] in the base body frame (2.3). Quaternions are [x, y, z, w] = [eps; eta], body -> inertial.

Two deliberate readings of the thesis, both so that x_tilde_2 = d/dt x_tilde_1 holds as Sections 3.2.1 and
4.2.1 require (see docs/controllers.md):

1. Orientation error. (2.8) as printed, vec(p^-1 (x) p_d), grows with (desired - actual), the opposite sense
   of eta1 - eta1_d and q - q_d; with it the surfaces (3.5) and (6.43) would be unstable on sigma = 0
   (d/dt eps_tilde = +eps_tilde). We use the standard error quaternion p_tilde = p_d^* (x) p (Fjellstad and
   Fossen), whose vector part is the negative of (2.8)'s and whose scalar part is the same:
       eps_tilde = eta_d eps - eta eps_d - S(eps_d) eps,   eta_tilde = eta eta_d + eps^T eps_d,
   and d/dt eps_tilde = 1/2 (eta_tilde I + S(eps_tilde)) (omega - R(p_tilde)^T omega_d) exactly.
2. Desired velocity. zeta_d holds the desired velocities expressed in the *actual* base frame:
   v_d = R(p)^T eta1_d_dot, omega_d = R(p_tilde)^T omega_d(desired frame). Then the position block of T in
   (3.4) is R(p) (the thesis writes R(p_tilde)), and d/dt (eta1 - eta1_d) = R(p) (v - v_d) exactly.
"""

from __future__ import annotations

import math

import numpy as np

from controller.laws.base import HosmoTerms, TrackingError, check_vector
from vehicle.so3 import (  # noqa: F401 (re-exported: the surfaces' SO(3) names)
    cross3,
    euler_from_quaternion,
    euler_rate_inverse,
    euler_rate_inverse_dot,
    euler_rate_matrix,
    is_finite,
    quat_multiply,
    quaternion_from_euler,
    skew,
)
from vehicle.so3 import unit_quat_to_matrix as quat_to_matrix


def je_inverse(euler: np.ndarray, n: int = 14) -> np.ndarray:
    """J_e(eta_2)^-1 of (2.11): zeta = J_e^-1 xi_e_dot, blocks R(eta_2)^T, E(eta_2), I."""
    out = np.eye(n)
    R = quat_to_matrix(quaternion_from_euler(euler))
    out[0:3, 0:3] = R.T
    out[3:6, 3:6] = euler_rate_inverse(euler)
    return out


def je_matrix(euler: np.ndarray, n: int = 14) -> np.ndarray:
    """J_e(eta_2) of (2.11): xi_e_dot = J_e zeta."""
    out = np.eye(n)
    out[0:3, 0:3] = quat_to_matrix(quaternion_from_euler(euler))
    out[3:6, 3:6] = euler_rate_matrix(euler)
    return out


# ---------------------------------------------------------------------------------------- tracking errors


def quaternion_error(p: np.ndarray, p_d: np.ndarray) -> tuple[np.ndarray, float]:
    """(eps_tilde, eta_tilde) of p_tilde = p_d^* (x) p, the orientation error of (2.8) (sign: module doc):
    eps_tilde = eta_d eps - eta eps_d - S(eps_d) eps."""
    x, y, z, w = p.tolist() if isinstance(p, np.ndarray) else p
    a, b, c, wd = p_d.tolist() if isinstance(p_d, np.ndarray) else p_d
    eps = np.array([wd * x - w * a - (b * z - c * y), wd * y - w * b - (c * x - a * z),
                    wd * z - w * c - (a * y - b * x)])  # fmt: skip
    return eps, w * wd + x * a + y * b + z * c


def tracking_error(
    x: np.ndarray,
    zeta: np.ndarray,
    position_d: np.ndarray,
    quaternion_d: np.ndarray,
    q_d: np.ndarray,
    velocity_d: np.ndarray | None = None,
    omega_d: np.ndarray | None = None,
    qdot_d: np.ndarray | None = None,
    zeta_r: np.ndarray | None = None,
    zeta_r_dot: np.ndarray | None = None,
    hosmo: HosmoTerms | None = None,
    checked: bool = True,
) -> TrackingError:
    """TrackingError (2.9) from the configuration x = [eta1, p, q], zeta and a reference sample.

    velocity_d: desired inertial velocity eta1_d_dot; omega_d: desired angular velocity in the desired body
    frame; qdot_d: desired joint rates (any None -> zeros). They are expressed in the actual base frame here.
    checked=False skips the input checks, for a caller whose inputs are float arrays of the right shapes,
    finite, with unit quaternions by construction (the controller tick: the estimator's state and the
    reference filter's sample; the law still checks that sigma and tau are finite).
    """
    if not checked:
        return _tracking_error(x, zeta, position_d, quaternion_d, q_d, velocity_d, omega_d, qdot_d, zeta_r,
                               zeta_r_dot, hosmo)  # fmt: skip
    x = np.asarray(x, dtype=float)
    nq = x.shape[0] - 7
    n = nq + 6
    if x.ndim != 1 or nq < 0 or not is_finite(x):
        raise ValueError(f"x: expected a finite configuration [eta1, p, q], got shape {x.shape}")
    zeta = check_vector("zeta", zeta, n)
    p = x[3:7]
    norm = math.sqrt(float(p @ p))
    if abs(norm - 1.0) > 1e-3:
        raise ValueError(f"x: quaternion norm {norm:.6f} is not 1")
    p = p / norm
    p_d = np.asarray(quaternion_d, dtype=float)
    if p_d.shape != (4,) or not is_finite(p_d) or abs(math.sqrt(p_d @ p_d) - 1.0) > 1e-3:
        raise ValueError(f"quaternion_d: expected a unit quaternion [x, y, z, w], got {p_d!r}")
    eps, eta = quaternion_error(p, p_d)
    R = quat_to_matrix(p)
    xi = np.empty(n)
    xi[0:3] = x[0:3] - check_vector("position_d", position_d, 3)
    xi[3:6] = eps
    xi[6:] = x[7:] - check_vector("q_d", q_d, nq)
    zeta_d = np.zeros(n)
    if velocity_d is not None:
        zeta_d[0:3] = R.T @ check_vector("velocity_d", velocity_d, 3)
    if omega_d is not None:  # R(p_tilde)^T omega_d = R^T R_d omega_d
        zeta_d[3:6] = R.T @ (
            quat_to_matrix(p_d / math.sqrt(float(p_d @ p_d))) @ check_vector("omega_d", omega_d, 3)
        )
    if qdot_d is not None:
        zeta_d[6:] = check_vector("qdot_d", qdot_d, nq)
    p_d = p_d / math.sqrt(float(p_d @ p_d))
    return TrackingError(xi, zeta, zeta_d, eta, R, zeta_r, zeta_r_dot, x, hosmo, p_d)


def _tracking_error(x, zeta, p1_d, p_d, q_d, v_d, w_d, qd_d, zeta_r, zeta_r_dot, hosmo) -> TrackingError:
    """tracking_error without the checks (same arithmetic)."""
    n = zeta.shape[0]
    p = x[3:7]
    eps, eta = quaternion_error(p, p_d)
    R = quat_to_matrix(p)
    xi = np.empty(n)
    xi[0:3] = x[0:3] - p1_d
    xi[3:6] = eps
    xi[6:] = x[7:] - q_d
    zeta_d = np.zeros(n)
    if v_d is not None:
        zeta_d[0:3] = R.T @ v_d
    if w_d is not None:
        zeta_d[3:6] = R.T @ (quat_to_matrix(p_d) @ w_d)
    if qd_d is not None:
        zeta_d[6:] = qd_d
    return TrackingError(xi, zeta, zeta_d, eta, R, zeta_r, zeta_r_dot, x, hosmo, p_d)


def tracking_error_euler(
    x,
    zeta,
    position_d,
    euler_d,
    q_d,
    velocity_d=None,
    omega_d=None,
    qdot_d=None,
    hosmo: HosmoTerms | None = None,
) -> TrackingError:
    """TrackingError with the Euler-angle error (2.12), eta2 - eta2_d wrapped to [-pi, pi) (what the PID
    (5.1)/(5.4) computes itself from err.x and err.quaternion_d, see euler_error)."""
    err = tracking_error(
        x,
        zeta,
        position_d,
        quaternion_from_euler(np.asarray(euler_d, dtype=float)),
        q_d,
        velocity_d,
        omega_d,
        qdot_d,
        hosmo=hosmo,
    )
    err.xi_tilde[3:6] = euler_error(err.x[3:7] / np.linalg.norm(err.x[3:7]), err.quaternion_d)
    return err


def euler_error(p: np.ndarray, p_d: np.ndarray) -> np.ndarray:
    """eta2 - eta2_d of (2.12) [rad]: zyx Euler angles of p minus those of p_d, each wrapped to [-pi, pi)."""
    d = euler_from_quaternion(p) - euler_from_quaternion(p_d)
    return (d + math.pi) % (2 * math.pi) - math.pi


# --------------------------------------------------------------------------------------------- T(p_tilde)


def t_apply(err: TrackingError, vec: np.ndarray) -> np.ndarray:
    """T(p_tilde) vec of (3.4) (position block R(p), see module docstring)."""
    out = vec.copy()
    if err.rotation is not None:
        out[0:3] = err.rotation @ vec[0:3]
    e = err.xi_tilde[3:6]
    w = vec[3:6]
    out[3:6] = 0.5 * (err.eta_tilde * w + cross3(e, w))
    return out


def t_inverse_apply(err: TrackingError, vec: np.ndarray, eta_min: float = 1e-3) -> np.ndarray:
    """T(p_tilde)^-1 vec, used by (4.11). The orientation block 1/2 (eta I + S(eps)) has the inverse
    2 (eta^2 I + eps eps^T - eta S(eps)) / (eta (eta^2 + |eps|^2)); |eta_tilde| is floored at eta_min
    (a 180 deg error, where the block is singular)."""
    out = vec.copy()
    if err.rotation is not None:
        out[0:3] = err.rotation.T @ vec[0:3]
    e = err.xi_tilde[3:6]
    eta = err.eta_tilde
    if abs(eta) < eta_min:
        eta = math.copysign(eta_min, eta if eta != 0.0 else 1.0)
    w = vec[3:6]
    out[3:6] = 2.0 * (eta * eta * w + e * (e @ w) - eta * cross3(e, w)) / (eta * (eta * eta + e @ e))
    return out


# --------------------------------------------------------------------------------------------- surfaces


def sigma_quaternion(err: TrackingError) -> np.ndarray:
    """(3.5)/(4.6): sigma_q = xi_tilde + T(p_tilde) (zeta - zeta_d)."""
    zt = err.zeta if err.zeta_d is None else err.zeta - err.zeta_d
    return err.xi_tilde + t_apply(err, zt)


def sigma_hosmo(err: TrackingError) -> np.ndarray:
    """(3.15)/(4.35): sigma_e_hat = (x1_hat - xi_e_d) + (x2_hat - J_e(eta2_d) zeta_d), where
    J_e(eta2_d) zeta_d = d/dt xi_e_d = x1_d_dot (the reference filter gives it directly)."""
    h = err.hosmo
    if h is None:
        raise ValueError("err.hosmo: the 'hosmo' surface needs HosmoTerms (controller.hosmo)")
    d = h.x1_hat - h.x1_d
    d[3:6] = (d[3:6] + math.pi) % (2 * math.pi) - math.pi
    return d + (h.x2_hat - h.x1_d_dot)


def zeta_r_virtual(err: TrackingError, kp: np.ndarray, kq: np.ndarray, ko=1.0) -> np.ndarray:
    """(6.43): zeta_r = zeta_d - Lambda xi_tilde, Lambda = diag(K_p R_I^B(p), sgn(eta_tilde) K_o, K_q);
    K_o = 1 (I3) is the thesis's (6.43), a larger K_o speeds up the attitude on sigma = 0 (our option)."""
    xi = err.xi_tilde
    zr = np.zeros_like(xi) if err.zeta_d is None else err.zeta_d.copy()
    pos = xi[0:3] if err.rotation is None else err.rotation.T @ xi[0:3]
    zr[0:3] -= kp * pos
    zr[3:6] -= (1.0 if err.eta_tilde >= 0.0 else -1.0) * ko * xi[3:6]
    zr[6:] -= kq * xi[6:]
    return zr


def sigma_srmtp(err: TrackingError) -> np.ndarray:
    """(7.7): sigma = zeta - zeta_r, zeta_r the SRMTP output (7.6)."""
    if err.zeta_r is None:
        raise ValueError("err.zeta_r: the 'srmtp' surface needs the SRMTP reference velocity (7.6)")
    return err.zeta - err.zeta_r


def surface(kind: str, err: TrackingError, kp=None, kq=None, ko=1.0) -> tuple[np.ndarray, np.ndarray | None]:
    """(sigma, zeta_r) for surface `kind`; zeta_r is None for the surfaces that have none."""
    if kind == "srmtp":
        return sigma_srmtp(err), err.zeta_r
    if kind == "virtual":
        zr = zeta_r_virtual(err, kp, kq, ko)
        return err.zeta - zr, zr
    if kind == "quaternion":
        return sigma_quaternion(err), None
    if kind == "hosmo":
        return sigma_hosmo(err), None
    raise ValueError(f"surface: unknown kind {kind!r} (valid: quaternion, hosmo, virtual, srmtp)")
