"""One controller tick without Zenoh: estimator -> reference -> (SRMTP) -> law -> allocation.


The node (controller/node.py) and the offline loop (controller/offline.py) both run this, so what is tested
offline is what runs on the bus. Per tick the vehicle kinematics are evaluated once at the estimate: T(q)
always, the end poses and end Jacobians only in SRMTP mode (each vehicle call is one Pinocchio pass).

Reference: a controller.references.Schedule (run through its third-order filter, references.Reference), a
references.Reference, or any object with `sample(t)` (`SetPoint` here, a constant one), each giving a sample
with `position`, `quaternion` ([x, y, z, w]), `q`, and optionally `velocity` (inertial), `omega` (desired
body frame), `qdot`. In SRMTP mode the task set-points are the poses of the
reference configuration: the front and back ends of x_d for (2.13), the centre-link pose and the front/back
pitch and yaw of x_d for (7.29) (our reconstruction; the thesis sets them by hand through a filter).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, NamedTuple

import numpy as np

import vehicle
from controller import laws
from controller.allocation import AllocationParams, allocate
from controller.config import ControllerConfig
from controller.ekf import Ekf
from controller.laws.base import params_from
from controller.so3 import euler_zyx, quat_to_matrix
from controller.srmtp import ReferenceRate, centre_jacobian, pitch_yaw_task, pose_task, srmtp
from controller.surfaces import tracking_error


@dataclasses.dataclass(frozen=True)
class ReferenceSample:
    position: np.ndarray
    quaternion: np.ndarray
    q: np.ndarray
    velocity: np.ndarray | None = None
    omega: np.ndarray | None = None
    qdot: np.ndarray | None = None


class SetPoint:
    """A constant reference (regulation), with the `sample(t)` interface of controller.references."""

    def __init__(self, position, quaternion, q):
        self._s = ReferenceSample(
            np.asarray(position, dtype=float), np.asarray(quaternion, dtype=float), np.asarray(q, dtype=float)
        )

    def sample(self, t: float) -> ReferenceSample:
        return self._s


class Measurements(NamedTuple):
    """What arrived this tick; None = missing. position_age_s: mocap exposure age at the tick time."""

    quaternion: np.ndarray | None = None
    q: np.ndarray | None = None
    position: np.ndarray | None = None
    position_age_s: float = 0.0


class TickOutput(NamedTuple):
    thrust: np.ndarray  # (m,) N, desired
    joint_torque: np.ndarray  # (n-1,) Nm, limited
    tau: np.ndarray  # (14,) commanded generalized force (law output)
    sigma: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    wrench_error: np.ndarray  # (6,) requested - achieved
    x_hat: np.ndarray
    zeta_hat: np.ndarray
    reference: ReferenceSample
    task_error: list  # SRMTP task errors (list of arrays), [] in trajectory mode
    compute_s: float


class Controller:
    """The controller's logic: build once from a description + ControllerConfig + reference, then `tick`."""

    def __init__(self, description: Any, config: ControllerConfig, reference: Any, hydro: Any = None):
        from controller import references

        if isinstance(reference, references.Schedule):
            reference = references.Reference(reference)
        if isinstance(reference, references.Reference):
            self._filter = reference
            self._sample = reference.update
        elif callable(getattr(reference, "sample", None)):
            self._filter = None
            self._sample = reference.sample
        else:
            raise ValueError("reference: expected a references.Schedule, a Reference or a sample(t) object")
        self.description = description
        self.config = config
        self.reference = reference
        self.model = vehicle.build(description, hydro if hydro is not None else vehicle.Hydro())
        self.data = vehicle.Data(self.model)
        self.law_data = vehicle.Data(self.model)
        self.nq = description.n_joints
        self.nv = 6 + self.nq
        params = params_from(laws.params_type(config.law), config.law_params(), config.law)
        if config.reference == "srmtp" and getattr(params, "surface", "srmtp") != "srmtp":
            params = dataclasses.replace(params, surface="srmtp")
        self.law = laws.make(config.law, params, n=self.nv, model=(self.model, self.law_data))
        self.alloc = AllocationParams.from_description(
            description,
            sigma_eps=config.allocation.sigma_eps,
            lambda_max=config.allocation.lambda_max,
            saturation=config.allocation.saturation,
            iterations=config.allocation.iterations,
        )
        self.f_max = np.asarray(self.alloc.f_max)
        self.ekf = Ekf(config.ekf, self.nq)
        self.rate = ReferenceRate(self.nv, config.zeta_r_dot_tau_s)
        self._lambdas = [np.asarray(g) for g in config.lambdas()]
        if config.reference == "srmtp" and config.tasks == "centre_pitch_yaw" and description.base_link != 5:
            raise ValueError("controller.tasks: 'centre_pitch_yaw' (7.29) needs the centre link 5 as base")
        self._ends_d_cache: tuple[Any, Any] | None = None

    def reset(self, x0: np.ndarray, zeta0: np.ndarray | None = None, t: float = 0.0):
        self.ekf.reset(x0, zeta0, t)
        if self._filter is not None:
            self._filter.reset(t)
        self.law.reset()
        self.rate.reset()
        self._ends_d_cache = None

    # ---------------------------------------------------------------------------------------------------

    def estimate(self, dt: float, meas: Measurements | None, truth=None) -> tuple[np.ndarray, np.ndarray]:
        """(x_hat, zeta_hat): the EKF step, or the plant's own state with observer = "truth"."""
        if self.config.observer in ("truth", "truth-velocity"):
            if truth is None:
                raise ValueError("observer 'truth' needs the plant state (offline studies only)")
            return np.asarray(truth[0], dtype=float), np.asarray(truth[1], dtype=float)
        m = meas or Measurements()
        self.ekf.step(dt, m.position, m.position_age_s, m.quaternion, m.q)
        return self.ekf.x, self.ekf.zeta

    def tick(self, t: float, dt: float, meas: Measurements | None = None, truth=None) -> TickOutput:
        """One control period: estimate, reference, law, allocation. truth = (x, zeta) for observer truth."""
        t0 = time.perf_counter()
        x, zeta = self.estimate(dt, meas, truth)
        self._kinematics(x)
        ref = self._sample(t)
        task_error: list = []
        zeta_r = zeta_r_dot = None
        if self.config.reference == "srmtp":
            tasks = self._tasks(x, ref)
            zeta_r = srmtp(tasks, self.config.srmtp)
            zeta_r_dot = self.rate.update(zeta_r, dt)
            task_error = [tk.error for tk in tasks]
        err = tracking_error(
            x, zeta, ref.position, ref.quaternion, ref.q,
            getattr(ref, "velocity", None), getattr(ref, "omega", None), getattr(ref, "qdot", None),
            zeta_r=zeta_r, zeta_r_dot=zeta_r_dot,
        )  # fmt: skip
        out = self.law.update(t, dt, err)
        B = self._B
        Bq = B[6:] if self.config.allocation.compensate_coupling else None
        a = allocate(out.tau, B[:6], self.alloc, Bq)
        return TickOutput(
            a.thrust, a.joint_torque, out.tau, out.sigma, out.k1, out.k2, a.wrench_error,
            x, zeta, ref, task_error, time.perf_counter() - t0,
        )  # fmt: skip

    # ---------------------------------------------------------------------------------------------------

    def _kinematics(self, x: np.ndarray) -> None:
        """One vehicle pass per tick: link body Jacobians J (9, 6, 14), link poses, B(q) (14 x m).

        vehicle.link_jacobians fills data.p / data.R (the link poses, vehicle.kinematics.update) in the same
        Pinocchio pass; B = sum over thrusters of J_link^T [d; s x d] is vehicle.thruster_jacobian's formula
        evaluated on those Jacobians (tests/test_controller_offline.py checks both against vehicle)."""
        m = self.model
        J = vehicle.link_jacobians(m, self.data, x)
        self._J, self._p, self._R = J, self.data.p, self.data.R
        self._B = np.einsum("kji,kj->ik", J[m.thruster_link], m.thruster_wrench)

    def _end_poses(self):
        """((p_front, R_front), (p_back, R_back), J_front, J_back) from this tick's kinematics (2.13)."""
        lf = self.description.links[-1].length_m / 2
        lb = self.description.links[0].length_m / 2
        Rf, Rb = self._R[-1], self._R[0]
        Jf, Jb = self._J[-1].copy(), self._J[0].copy()
        Jf[:3] -= np.array([[0, 0, 0], [0, 0, -lf], [0, lf, 0]]) @ Jf[3:]  # v' = v - S(s) w, s = [lf, 0, 0]
        Jb[:3] -= np.array([[0, 0, 0], [0, 0, lb], [0, -lb, 0]]) @ Jb[3:]  # s = [-lb, 0, 0]
        return (self._p[-1] + lf * Rf[:, 0], Rf), (self._p[0] - lb * Rb[:, 0], Rb), Jf, Jb

    def _reference_poses(self, ref):
        """Set-points of the tasks from the reference configuration x_d (cached while x_d is unchanged)."""
        key = (tuple(ref.position), tuple(ref.quaternion), tuple(ref.q))
        if self._ends_d_cache is None or self._ends_d_cache[0] != key:
            xd = np.concatenate([ref.position, ref.quaternion, ref.q])
            self._ends_d_cache = (key, vehicle.end_poses(self.model, self.law_data, xd))
        return self._ends_d_cache[1]

    def _tasks(self, x: np.ndarray, ref) -> list:
        (pf_d, Rf_d), (pb_d, Rb_d) = self._reference_poses(ref)
        (pf, Rf), (pb, Rb), Jf, Jb = self._end_poses()
        L = self._lambdas
        if self.config.tasks == "front_back_pose":  # (2.13)
            return [
                pose_task(pf, Rf, Jf, pf_d, Rf_d, L[0], level=1, name="front_pose"),
                pose_task(pb, Rb, Jb, pb_d, Rb_d, L[1], level=2, name="back_pose"),
            ]
        # (7.29): centre-link pose, then front and back pitch/yaw, both projected by N_1 only
        R = quat_to_matrix(x[3:7])
        Rd = quat_to_matrix(ref.quaternion)
        ef, eb = euler_zyx(Rf_d), euler_zyx(Rb_d)
        return [
            pose_task(x[:3], R, centre_jacobian(self.nv), ref.position, Rd, L[0], name="centre_pose"),
            pitch_yaw_task(Rf, Jf, ef[1], ef[2], L[1], level=2, name="front_pitch_yaw"),
            pitch_yaw_task(Rb, Jb, eb[1], eb[2], L[2], level=2, name="back_pitch_yaw"),
        ]
