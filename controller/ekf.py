"""Extended Kalman filter on the kinematic model (2.6), as in the 2020 rig (Section 2.4.2).

Inputs: mocap position of the base link (Qualisys), base-link orientation and joint angles (Eelume Suite).
Output: the configuration x = [eta_1, p, q] (15) and the velocity zeta = [v, omega, q_dot] (14) of (2.3).

Model (constant velocity, zeta a random walk driven by white acceleration noise):

    eta_1_dot = R(p) v,   p_dot = J_{k,oq}(p) omega,   q_dot = q_dot,   zeta_dot = w   (2.6)

Orientation is handled as an *error-state* (multiplicative) filter: the nominal orientation is a unit
quaternion, renormalised after every step; the filter's 28-dim error state is
[d_eta_1 (inertial), d_theta (body rotation vector, R_true = R Exp(d_theta)), d_q, d_zeta]; after each update
the error is injected into the nominal state and reset to zero (the small reset Jacobian is neglected).

Measurements are applied when they arrive (predict every tick, update with what came): each group is gated
with its Mahalanobis distance d^2 = r^T S_gg^-1 r (its own block of the innovation covariance) against a
chi-square threshold, rejections are counted, and the accepted groups are applied in one stacked update.
After `max_rejections` consecutive rejections of one group the next measurement of that group is accepted
with that group's covariance re-initialised (re-acquisition after a real jump, so one bad patch cannot
lock the filter out). The mocap position may be older than the filter time (its exposure instant): with
`latency_compensation` the predicted measurement is eta_1 - age R v (first order), and its Jacobian includes
the orientation and velocity columns.

Why not filterpy's ExtendedKalmanFilter: gating needs each group's innovation covariance before the update is
committed, the error-state injection and reset live outside an additive filter, and groups come and go
(missing mocap, latency). filterpy's filter does one plain predict + update faster (about 2x, measured in
benchmarks/bench_controller.py) but none of that; this step costs ~0.15 ms, inside the 1 ms tick budget.
filterpy is used where it fits: the discrete white-noise process covariance blocks
(filterpy.common.Q_discrete_white_noise).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from filterpy.common import Q_discrete_white_noise
from scipy.linalg import lapack

from vehicle.so3 import exp3, is_finite, quat_exp_step, quat_log_error, quat_to_matrix, skew

GROUPS = ("position", "orientation", "joints")


@dataclasses.dataclass(frozen=True)
class EkfParams:
    """Noise levels (1-sigma, SI units) and gates.

    Defaults: the lab profile's sensors (1 mm mocap, ~0.05 deg robot orientation and joints) and process noise
    high enough for a fast velocity estimate: the centre link's roll with the joints free (the 'twist' of the
    C-shape: roll inertia ~0.3 kg m^2, no roll added mass) is a fast mode, and a slow estimate (e.g. 0.5
    rad/s^2) destabilises it under the Table 6.3 GSTA within a second (tests/test_controller_closed_loop.py).
    """

    position_std_m: float = 0.001
    orientation_std_rad: float = 0.001
    joint_std_rad: float = 0.001
    linear_accel_std: float = 2.0  # m/s^2, white acceleration driving v
    angular_accel_std: float = 20.0  # rad/s^2, driving omega
    joint_accel_std: float = 20.0  # rad/s^2, driving q_dot
    initial_velocity_std: float = 0.05
    gate_position: float = 16.27  # chi-square, 3 dof, p = 0.999
    gate_orientation: float = 16.27  # 3 dof
    gate_joints: float = 26.12  # 8 dof
    gate: bool = True
    max_rejections: int = 50
    latency_compensation: bool = True

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool):
                continue
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"EkfParams.{f.name} must be finite and > 0, got {v!r}")


class Ekf:
    """Mutable filter state beside immutable EkfParams. n_joints = n - 1."""

    def __init__(self, params: EkfParams = EkfParams(), n_joints: int = 8):
        self.params = params
        self.nq = n_joints
        self.nv = 6 + n_joints
        self.ne = 6 + n_joints + self.nv  # error-state dimension (28 for n = 9)
        self._ip = slice(0, 3)
        self._ith = slice(3, 6)
        self._iq = slice(6, 6 + n_joints)
        self._iz = slice(6 + n_joints, self.ne)
        p = params
        self._R_pos = np.eye(3) * p.position_std_m**2
        self._R_ori = np.eye(3) * p.orientation_std_rad**2
        self._R_q = np.eye(n_joints) * p.joint_std_rad**2
        self._eye, self._eye3, self._eye_q = np.eye(self.ne), np.eye(3), np.eye(n_joints)
        self._eye_k = np.eye(max(3, n_joints))
        self._stacks: dict = {}
        self._gates = dict(groups_gate(params))
        self.reset(np.concatenate([np.zeros(3), [0, 0, 0, 1.0], np.zeros(n_joints)]))

    # --- state -----------------------------------------------------------------------------------------

    def reset(self, x0: np.ndarray, zeta0: np.ndarray | None = None, t: float = 0.0):
        """Start at configuration x0 (15) with velocity zeta0 (default zero) and a matching covariance."""
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (7 + self.nq,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"Ekf.reset: x0 must be finite with shape ({7 + self.nq},), got {x0.shape}")
        self.position = x0[:3].copy()
        self.quaternion = x0[3:7] / np.linalg.norm(x0[3:7])
        self.q = x0[7:].copy()
        self.zeta = np.zeros(self.nv) if zeta0 is None else np.array(zeta0, dtype=float)
        if self.zeta.shape != (self.nv,):
            raise ValueError(f"Ekf.reset: zeta0 must have shape ({self.nv},)")
        p = self.params
        d = np.concatenate(
            [
                np.full(3, p.position_std_m**2),
                np.full(3, p.orientation_std_rad**2),
                np.full(self.nq, p.joint_std_rad**2),
                np.full(self.nv, p.initial_velocity_std**2),
            ]
        )
        self.P = np.diag(d)
        self.t = float(t)
        self.rejected = dict.fromkeys(GROUPS, 0)
        self.accepted = dict.fromkeys(GROUPS, 0)
        self._streak = dict.fromkeys(GROUPS, 0)
        self.last_d2 = dict.fromkeys(GROUPS, 0.0)

    @property
    def x(self) -> np.ndarray:
        """Configuration estimate [eta_1, p, q] (15)."""
        return np.concatenate([self.position, self.quaternion, self.q])

    @property
    def rotation(self) -> np.ndarray:
        return quat_to_matrix(self.quaternion)

    # --- predict ---------------------------------------------------------------------------------------

    def predict(self, dt: float):
        """Propagate the nominal state through (2.6) with constant zeta and the covariance through F, Q."""
        if not (dt > 0 and np.isfinite(dt)):
            raise ValueError(f"Ekf.predict: dt must be finite and > 0, got {dt!r}")
        z = self.zeta
        v, w = z[:3], z[3:6]
        R = quat_to_matrix(self.quaternion)
        E_half = exp3(0.5 * dt * w)
        self.position = self.position + dt * (R @ (E_half @ v))  # R_mid = R Exp(dt w / 2)
        self.quaternion = quat_exp_step(self.quaternion, dt * w)
        self.q = self.q + dt * z[6:]
        # error-state transition: the constant blocks are set once per dt (_transition), these three per tick
        F = self._transition(dt)
        z0 = self._iz.start
        F[0:3, 3:6] = -dt * (R @ skew(v))
        F[0:3, z0 : z0 + 3] = dt * R
        F[3:6, 3:6] = (E_half @ E_half).T  # Exp(-dt w)
        self.P = F @ self.P @ F.T + self._Q(dt, R)
        self.t += dt

    def _transition(self, dt: float) -> np.ndarray:
        """The reused F of this dt: identity, d(theta)/d(omega) = dt I, d(q)/d(qdot) = dt I (constant)."""
        if getattr(self, "_f_dt", None) != dt:
            F = np.eye(self.ne)
            z0 = self._iz.start
            F[self._ith, z0 + 3 : z0 + 6] = dt * self._eye3
            F[self._iq, z0 + 6 : self._iz.stop] = dt * self._eye_q
            self._F, self._f_dt = F, dt
        return self._F

    def _Q(self, dt: float, R: np.ndarray) -> np.ndarray:
        """White-acceleration process noise: 2x2 blocks [[dt^4/4, dt^3/2], [dt^3/2, dt^2]] per coordinate
        (filterpy's Q_discrete_white_noise), the position-velocity block rotated by R (v is in the body)."""
        if getattr(self, "_q_dt", None) != dt:
            k = Q_discrete_white_noise(dim=2, dt=dt, var=1.0)
            p = self.params
            Q = np.zeros((self.ne, self.ne))
            z0 = self._iz.start
            blocks = (
                (self._ip, slice(z0, z0 + 3), p.linear_accel_std**2),
                (self._ith, slice(z0 + 3, z0 + 6), p.angular_accel_std**2),
                (self._iq, slice(z0 + 6, self.ne), p.joint_accel_std**2),
            )
            for ia, ib, var in blocks:
                eye = np.eye(ia.stop - ia.start)
                Q[ia, ia] = k[0, 0] * var * eye
                Q[ia, ib] = Q[ib, ia] = k[0, 1] * var * eye
                Q[ib, ib] = k[1, 1] * var * eye
            self._Qbase, self._q_dt = Q, dt
            self._q_cross = k[0, 1] * p.linear_accel_std**2
        Q = self._Qbase.copy()
        z0 = self._iz.start
        Q[0:3, z0 : z0 + 3] = self._q_cross * R
        Q[z0 : z0 + 3, 0:3] = self._q_cross * R.T
        return Q

    # --- updates ---------------------------------------------------------------------------------------

    def update_position(self, position: np.ndarray, age: float = 0.0) -> bool:
        """Mocap position of the base link, exposed `age` seconds before the filter time. True if accepted."""
        return self.update(position=position, position_age=age)["position"]

    def update_orientation(self, quaternion: np.ndarray) -> bool:
        """Base-link orientation [x, y, z, w] from the robot. Residual Log(R_hat^T R_meas) (body frame)."""
        return self.update(quaternion=quaternion)["orientation"]

    def update_joints(self, q: np.ndarray) -> bool:
        """Joint angles from the robot."""
        return self.update(q=q)["joints"]

    def update(self, position=None, position_age: float = 0.0, quaternion=None, q=None) -> dict:
        """One update with whichever measurements are given (None = missing); returns {group: accepted}.

        Each group is gated on its own (its marginal Mahalanobis distance, with the diagonal block of S),
        then the accepted groups are applied together in one stacked update."""
        groups = []  # (name, residual, H block rows (k, ne), R block, gate, state slice)
        if quaternion is not None:
            pq = _vector(quaternion, 4, "Ekf.update_orientation: quaternion")
            nrm = math.sqrt(float(pq @ pq))
            if abs(nrm - 1.0) > 0.1:
                raise ValueError(f"Ekf.update_orientation: quaternion norm {nrm:.3f} is not ~1")
            r = quat_log_error(self.quaternion, pq)  # Log(R_hat^T R_meas)
            groups.append(("orientation", r, None, self._R_ori, self.params.gate_orientation, self._ith))
        if q is not None:
            z = _vector(q, self.nq, "Ekf.update_joints: q")
            groups.append(("joints", z - self.q, None, self._R_q, self.params.gate_joints, self._iq))
        if position is not None:
            z = _vector(position, 3, "Ekf.update_position: position")
            age = float(position_age)
            if not (math.isfinite(age) and age >= 0):
                raise ValueError(f"Ekf.update_position: age must be finite and >= 0, got {position_age!r}")
            H = None
            r = z - self.position
            if self.params.latency_compensation and age > 0:
                R = quat_to_matrix(self.quaternion)
                v = self.zeta[:3]
                H = np.zeros((3, self.ne))
                H[:, self._ip] = self._eye3
                H[:, self._ith] = age * (R @ skew(v))
                z0 = self._iz.start
                H[:, z0 : z0 + 3] = -age * R
                r = r + age * (R @ v)
            groups.append(("position", r, H, self._R_pos, self.params.gate_position, self._ip))
        result: dict = {}
        if not groups:
            return result
        p = self.params
        for name, _r, _H, Rm, _g, idx in groups:
            if p.gate and self._streak[name] >= p.max_rejections:
                # re-acquisition: forget what the filter believed about this group, then accept
                self.P[idx, :] = 0.0
                self.P[:, idx] = 0.0
                self.P[idx, idx] = np.eye(idx.stop - idx.start) * (1e4 * float(Rm[0, 0]))
        sizes = [len(g[1]) for g in groups]
        key = tuple(g[0] for g in groups)
        Hs, Rs, blockf, starts = self._stack(key, groups, sizes)
        rs = np.concatenate([g[1] for g in groups])
        PHt = self.P @ Hs.T
        S = Hs @ PHt + Rs
        # each group's own Mahalanobis distance r_g^T S_gg^-1 r_g, all groups in one block-diagonal solve
        w = _spd_solve(S * blockf, rs)
        d2s = np.add.reduceat(rs * w, starts).tolist()
        accept = None  # all rows, unless a group is rejected
        row = 0
        for (name, *_), n, d2 in zip(groups, sizes, d2s, strict=True):
            self.last_d2[name] = d2
            if p.gate and d2 > self._gates[name] and self._streak[name] < p.max_rejections:
                self.rejected[name] += 1
                self._streak[name] += 1
                result[name] = False
                if accept is None:
                    accept = np.ones(len(rs), dtype=bool)
                accept[row : row + n] = False
            else:
                self._streak[name] = 0
                self.accepted[name] += 1
                result[name] = True
            row += n
        if accept is None or accept.any():
            if accept is not None:
                PHt, S, rs = PHt[:, accept], S[np.ix_(accept, accept)], rs[accept]
            K = _spd_solve(S, PHt.T).T  # P H^T S^-1 (S symmetric)
            P = self.P - K @ PHt.T  # (I - K H) P
            self.P = 0.5 * (P + P.T)
            self._inject(K @ rs)
        return result

    def _stack(self, key, groups, sizes):
        """Stacked H, R, the block-diagonal mask (as floats) and group starts. The selection structure is
        cached per group set; a group with its own H rows (the latency-compensated position) gets them
        written into a copy."""
        cached = self._stacks.get(key)
        if cached is None:
            k = sum(sizes)
            Hs = np.zeros((k, self.ne))
            Rs = np.zeros((k, k))
            block = np.zeros((k, k))
            row = 0
            for (_n, _r, _H, Rm, _g, idx), n in zip(groups, sizes, strict=True):
                Hs[row : row + n, idx] = self._eye_k[:n, :n]
                Rs[row : row + n, row : row + n] = Rm
                block[row : row + n, row : row + n] = 1.0
                row += n
            cached = self._stacks[key] = (Hs, Rs, block, np.cumsum([0] + sizes[:-1]))
        if all(g[2] is None for g in groups):
            return cached
        Hs = cached[0].copy()
        row = 0
        for (_n, _r, H, *_), n in zip(groups, sizes, strict=True):
            if H is not None:
                Hs[row : row + n] = H
            row += n
        return (Hs, *cached[1:])

    def _inject(self, dx: np.ndarray):
        self.position = self.position + dx[self._ip]
        self.quaternion = quat_exp_step(self.quaternion, dx[self._ith])
        self.q = self.q + dx[self._iq]
        self.zeta = self.zeta + dx[self._iz]

    def step(self, dt: float, position=None, position_age: float = 0.0, quaternion=None, q=None) -> dict:
        """One tick: predict by dt, then update with whichever measurements arrived (None = missing)."""
        self.predict(dt)
        return self.update(position, position_age, quaternion, q)


def groups_gate(p: EkfParams) -> tuple[tuple[str, float], ...]:
    """Chi-square gate per measurement group."""
    return (("position", p.gate_position), ("orientation", p.gate_orientation), ("joints", p.gate_joints))


def _spd_solve(S: np.ndarray, b: np.ndarray) -> np.ndarray:
    """S^-1 b for a symmetric positive definite S (LAPACK dposv: Cholesky, ~2x cheaper per call here than
    np.linalg.solve's wrapper); falls back to a general solve if S is not numerically SPD."""
    _, x, info = lapack.dposv(S, b)
    if info != 0:
        return np.linalg.solve(S, b)
    return x


def _vector(a, n: int, what: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{what} must have shape ({n},), got {a.shape}")
    if not is_finite(a):
        raise ValueError(f"{what} is not finite: {a}")
    return a
