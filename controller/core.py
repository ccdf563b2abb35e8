"""One controller tick without Zenoh: estimator -> reference -> (SRMTP) -> law -> allocation.


The node (controller/node.py) runs this on either transport (Zenoh, or in one process: ops.inproc, the loop
the closed-loop tests run). Per tick the vehicle kinematics are evaluated once at the estimate: T(q)
always, the end poses and end Jacobians only in SRMTP mode (each vehicle call is one Pinocchio pass).

Reference: a controller.references.Schedule (run through its third-order filter, references.Reference), a
references.Reference, or any object with `sample(t)` (`SetPoint` here, a constant one), each giving a sample
with `position`, `quaternion` ([x, y, z, w]), `q`, and optionally `velocity` (inertial), `omega` (desired
body frame), `qdot`. In SRMTP mode the task set-points are the poses of the
reference configuration: the front and back ends of x_d for (2.13), the centre-link pose and the front/back
pitch and yaw of x_d for (7.29) (our reconstruction; the thesis sets them by hand through a filter).

Ahead of the tick (`prepare`): the node calls ``prepare(t_next, dt_next)`` once its command is on the wire, to
do the next tick's work that needs no measurement: the EKF's time update (2.6) by dt_next and the reference at
t_next. `tick` then uses them when its (t, dt) match, so a lockstep run with prepare is the same run, bit for
bit, as one without (tests/test_controller_loop.py); a longer dt (real time, after a skipped tick) predicts
the remainder and re-samples the reference.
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
from controller.hosmo import Hosmo, HosmoParams
from controller.laws.base import params_from
from controller.srmtp import ReferenceRate, centre_jacobian, pitch_yaw_task, pose_task, srmtp
from controller.surfaces import je_inverse, je_matrix, tracking_error
from vehicle.kinematics import centre_jacobians, centre_poses
from vehicle.so3 import euler_from_quaternion, euler_zyx, quat_to_matrix, quaternion_from_euler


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
        self.law_model = self.law.model
        self.alloc = AllocationParams.from_description(
            description,
            sigma_eps=config.allocation.sigma_eps,
            lambda_max=config.allocation.lambda_max,
            saturation=config.allocation.saturation,
            iterations=config.allocation.iterations,
        )
        self.f_max = np.asarray(self.alloc.f_max)
        self.ekf = Ekf(config.ekf, self.nq)
        self.hosmo = None
        if config.observer == "hosmo":
            L = config.hosmo.gain(config.preset_hosmo_L())
            self.hosmo = Hosmo(HosmoParams(L=L, wrap_orientation=config.hosmo.wrap_orientation), self.nv)
        self.position_mode = description.joint_mode == "position"
        self._checked = self._filter is None or config.observer not in ("ekf", "hosmo")
        self.rate = ReferenceRate(self.nv, config.zeta_r_dot_tau_s)
        self._lambdas = [np.asarray(g, dtype=float) for g in config.lambdas()]
        if config.reference == "srmtp" and config.tasks == "centre_pitch_yaw" and description.base_link != 5:
            raise ValueError("controller.tasks: 'centre_pitch_yaw' (7.29) needs the centre link 5 as base")
        self._ends_d_cache: tuple[Any, Any] | None = None
        from vehicle.model import x_to_pin

        self._x_to_pin = x_to_pin
        n_links = self.model.n_links
        links = sorted({0, n_links - 1, *(int(k) for k in self.model.thruster_link)})
        self._kin_links = tuple(links)
        tw = self.model.thruster_wrench
        self._thr_map = np.zeros((len(links) * 6, len(tw)))  # stacked Jacobian rows -> B(q) columns
        for k, link in enumerate(self.model.thruster_link):
            self._thr_map[6 * links.index(int(link)) : 6 * links.index(int(link)) + 6, k] = tw[k]
        self._end_rows = [links.index(0), links.index(n_links - 1)]
        self._end_links = (0, n_links - 1)
        lf = self._l_front = description.links[-1].length_m / 2
        lb = self._l_back = description.links[0].length_m / 2
        self._S_front = np.array([[0, 0, 0], [0, 0, -lf], [0, lf, 0]], dtype=float)
        self._S_back = np.array([[0, 0, 0], [0, 0, lb], [0, -lb, 0]], dtype=float)
        self._X_front, self._X_back = np.eye(6), np.eye(6)  # [I, -S(s); 0, I]: the end frames' shift
        self._X_front[:3, 3:] = -self._S_front
        self._X_back[:3, 3:] = -self._S_back
        self._predicted_s, self._prepared_ref = 0.0, None  # see prepare()

    def reset(self, x0: np.ndarray, zeta0: np.ndarray | None = None, t: float = 0.0):
        self.ekf.reset(x0, zeta0, t)
        if self.hosmo is not None:  # x1_hat = xi_e(x0), x2_hat = J_e zeta0 (zero by default)
            y0 = _xi_e(np.asarray(x0, dtype=float))
            self.hosmo.reset(y0, None if zeta0 is None else je_matrix(y0[3:6], self.nv) @ zeta0)
            self._je_inv = je_inverse(y0[3:6], self.nv)
        if self._filter is not None:
            self._filter.reset(t)
        self.law.reset()
        self.rate.reset()
        self._ends_d_cache = None
        self._predicted_s = 0.0  # EKF time update already done by prepare() for the coming tick [s]
        self._prepared_ref: tuple[float, Any] | None = None

    def prepare(self, t_next: float, dt_next: float) -> None:
        """The next tick's work that needs no measurement, done now (module docstring): the EKF's time update
        by dt_next (observer "ekf") and the reference sample at t_next."""
        if self.config.observer == "ekf" and self._predicted_s == 0.0:
            self.ekf.predict(dt_next)
            self._predicted_s = float(dt_next)
        self._prepared_ref = (float(t_next), self._sample(t_next))

    # ---------------------------------------------------------------------------------------------------

    def estimate(self, dt: float, meas: Measurements | None, truth=None) -> tuple[np.ndarray, np.ndarray]:
        """(x_hat, zeta_hat): the EKF step, or the plant's own state with observer = "truth"."""
        if self.config.observer in ("truth", "truth-velocity"):
            if truth is None:
                raise ValueError("observer 'truth' needs the plant state (offline studies only)")
            return np.asarray(truth[0], dtype=float), np.asarray(truth[1], dtype=float)
        m = meas or Measurements()
        if self.hosmo is not None:
            return self._hosmo_correct(m)
        done, self._predicted_s = self._predicted_s, 0.0
        if dt > done + 1e-12:
            self.ekf.predict(dt - done)  # the whole time update, or what prepare() left of it
        elif dt < done - 1e-12:
            raise ValueError(f"tick dt {dt} s is shorter than the prepared time update {done} s")
        self.ekf.update(m.position, m.position_age_s, m.quaternion, m.q)
        return self.ekf.x, self.ekf.zeta

    def _hosmo_correct(self, m: Measurements) -> tuple[np.ndarray, np.ndarray]:
        """The HOSMO's correction (3.11) on y = xi_e of the measured pose; -> (x_hat, zeta_hat).

        y = [mocap position, zyx Euler angles of the robot's orientation, joints] (2.10). A missing group
        keeps y = x1_hat there (no correction: the observer predicts through it). The mocap position, exposed
        `position_age_s` before the tick, is advanced by age * x2_hat (latency_compensation). Returned:
        x_hat = [x1_hat position, quaternion of the x1_hat Euler angles, x1_hat joints] and
        zeta_hat = J_e(eta2_hat)^-1 x2_hat (as (5.4))."""
        obs = self.hosmo
        y = obs.x1.copy()
        if m.position is not None:
            y[0:3] = m.position
            if self.config.hosmo.latency_compensation and m.position_age_s > 0.0:
                y[0:3] += m.position_age_s * obs.x2[0:3]
        if m.quaternion is not None:
            y[3:6] = euler_from_quaternion(_unit(m.quaternion, "meas.quaternion"))
        if m.q is not None:
            y[6:] = m.q
        obs.correct(y)
        x1 = obs.x1
        self._je_inv = je_inverse(x1[3:6], self.nv)
        x = np.concatenate([x1[0:3], quaternion_from_euler(x1[3:6]), x1[6:]])
        return x, self._je_inv @ obs.x2

    def _hosmo_predict(self, dt: float, x: np.ndarray, thrust: np.ndarray, joint_torque: np.ndarray) -> None:
        """Integrate (3.10) over dt with the known input b = J_e M^-1 tau_applied, tau_applied = B(q) f +
        [0; tau_q] (the generalized force the allocation delivers; position-mode joints (2016): the servo's
        torque is not known here, so tau_q = 0 and x3_hat absorbs it)."""
        tau = self._B @ thrust
        M = self.law_model.mass_matrix(x)
        if self.position_mode:  # joints held by their servo: the base responds as one rigid body
            acc = np.zeros(self.nv)
            acc[:6] = np.linalg.solve(M[:6, :6], tau[:6])
        else:
            tau[6:] += joint_torque
            acc = np.linalg.solve(M, tau)
        self.hosmo.predict(dt, je_matrix(self.hosmo.x1[3:6], self.nv) @ acc)

    def _hosmo_terms(self, ref):
        x1_d, x1_d_dot, x1_d_ddot = _xi_e_reference(ref, self.nq)
        return self.hosmo.terms(x1_d, x1_d_dot, x1_d_ddot, self._je_inv)

    def tick(self, t: float, dt: float, meas: Measurements | None = None, truth=None) -> TickOutput:
        """One control period: estimate, reference, law, allocation. truth = (x, zeta) for observer truth."""
        t0 = time.perf_counter()
        x, zeta = self.estimate(dt, meas, truth)
        self._kinematics(x)
        prepared, self._prepared_ref = self._prepared_ref, None
        ref = prepared[1] if prepared is not None and prepared[0] == t else self._sample(t)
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
            hosmo=None if self.hosmo is None else self._hosmo_terms(ref),
            checked=self._checked,  # unchecked: the filter's samples and the estimators' states (clean)
        )  # fmt: skip
        out = self.law.update(t, dt, err)
        B = self._B
        Bq = B[6:] if self.config.allocation.compensate_coupling else None
        a = allocate(out.tau, B[:6], self.alloc, Bq, checked=False)
        if self.hosmo is not None:
            self._hosmo_predict(dt, x, a.thrust, a.joint_torque)
        return TickOutput(
            a.thrust, a.joint_torque, out.tau, out.sigma, out.k1, out.k2, a.wrench_error,
            x, zeta, ref, task_error, time.perf_counter() - t0,
        )  # fmt: skip

    # ---------------------------------------------------------------------------------------------------

    def _kinematics(self, x: np.ndarray) -> None:
        """One vehicle pass per tick: pin.computeJointJacobians, then the body Jacobians
        (pin.getFrameJacobian, LOCAL, Pinocchio's columns) of only the link centres this tick uses (the
        thrusters' links and the two end links), from them B(q) (14 x m) = sum over thrusters of
        J_link^T [d; s x d] (vehicle.thruster_jacobian's formula) and, in SRMTP mode, the two end links'
        Jacobians in the thesis's columns and poses (tests/test_controller_loop.py and
        tests/test_speed_equivalence.py check them against the vehicle functions). x is the estimator's
        (finite by construction; tracking_error checks it)."""
        m = self.model
        Js = centre_jacobians(m, self.data, self._x_to_pin(m, x), self._kin_links)  # (k, 6, 14), Pinocchio
        B = Js.reshape(-1, Js.shape[2]).T @ self._thr_map  # column k: J_{link k}^T w_k
        if m.identity_order:
            self._B, self._J_ends = B, Js[self._end_rows]
        else:
            self._B, self._J_ends = B[m.v_inv], Js[self._end_rows][:, :, m.v_inv]
        if self.config.reference == "srmtp":
            self._p_ends, self._R_ends = centre_poses(m, self.data, self._end_links)  # link 1, link 9

    def _end_poses(self):
        """((p_front, R_front), (p_back, R_back), J_front, J_back) from this tick's kinematics (2.13)."""
        lf, lb = self._l_front, self._l_back
        (pb, pf), (Rb, Rf) = self._p_ends, self._R_ends
        Jb, Jf = self._J_ends
        Jf = self._X_front @ Jf  # v' = v - S(s) w, s = [lf, 0, 0]
        Jb = self._X_back @ Jb  # s = [-lb, 0, 0]
        return (pf + lf * Rf[:, 0], Rf), (pb - lb * Rb[:, 0], Rb), Jf, Jb

    def _reference_poses(self, ref):
        """Set-points of the tasks from the reference configuration x_d (cached while x_d is unchanged)."""
        key = b"".join(np.asarray(a, dtype=float).tobytes() for a in (ref.position, ref.quaternion, ref.q))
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
                pose_task(pf, Rf, Jf, pf_d, Rf_d, L[0], level=1, name="front_pose", checked=False),
                pose_task(pb, Rb, Jb, pb_d, Rb_d, L[1], level=2, name="back_pose", checked=False),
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


def _unit(p, what: str) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    n = float(np.sqrt(p @ p)) if p.shape == (4,) else 0.0
    if not (abs(n - 1.0) < 0.1):
        raise ValueError(f"{what}: expected a unit quaternion [x, y, z, w], got {p!r}")
    return p / n


def _xi_e(x: np.ndarray) -> np.ndarray:
    """xi_e = [eta1, eta2 (zyx Euler), q] (2.10) of a configuration [eta1, p, q]."""
    return np.concatenate([x[0:3], euler_from_quaternion(_unit(x[3:7], "x quaternion")), x[7:]])


def _xi_e_reference(ref, nq: int):
    """(xi_e_d, d/dt, d2/dt2) of a reference sample: references.ReferenceSample has them; a constant
    reference (SetPoint, or any sample without them) has zero derivatives."""
    if hasattr(ref, "xi_e"):
        return ref.xi_e, ref.xi_e_dot, ref.xi_e_ddot
    x1 = np.concatenate([ref.position, euler_from_quaternion(_unit(ref.quaternion, "quaternion_d")), ref.q])
    return x1, np.zeros(6 + nq), np.zeros(6 + nq)
