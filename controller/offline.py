"""The closed loop without Zenoh: controller.core.Controller around plant_emulator.Plant (tests, studies).

    res = run_offline(vehicle.eelume_2020(), PlantConfig.profile("ideal"), ControllerConfig(...),
                      schedule, duration=60.0, control_hz=100, seed=0, initial=...)

Each control period k (t_k = k / control_hz): measure the plant (robot orientation and joint angles, mocap
position, optional seeded Gaussian noise), run one controller tick, map the desired thrust through the
driver's linear map (command = 100 f / f_max, clipped to [-100, 100], Section 2.4.2) and the joint torques
(clipped to the limit; position-mode joints, 2016: the reference angles q_d instead, as the node's
`joint_reference`), and step the plant by one period. The lockstep rig does the same over the bus.
With ``command_delay_ticks`` d > 0 the step out of t_k takes the command of tick k-d instead (none, i.e.
zero thrust and torque or the joints held, for k < d), as the rig's plant does with
``scenario.command_delay_ticks``.

This module is a test/study harness: it is the only controller module that imports plant_emulator, and it
does so inside `run_offline` (the controller process itself never does; docs/ARCHITECTURE.md).
"""

from __future__ import annotations

import collections
import dataclasses
from typing import Any

import numpy as np

from bus.clock import period_s
from controller.allocation import thrust_to_command
from controller.config import ControllerConfig
from controller.core import Controller, Measurements
from controller.so3 import exp3, matrix_to_quat, quat_to_matrix


@dataclasses.dataclass(frozen=True)
class MeasurementNoise:
    """1-sigma noise added to what the controller sees (none by default: the ideal profile)."""

    position_std_m: float = 0.0
    orientation_std_rad: float = 0.0
    joint_std_rad: float = 0.0


@dataclasses.dataclass
class OfflineResult:
    """Arrays over K control ticks (row k = tick k, state at t_k before the step)."""

    t: np.ndarray  # (K,)
    position: np.ndarray  # (K, 3) true base position
    quaternion: np.ndarray  # (K, 4)
    q: np.ndarray  # (K, n-1)
    zeta: np.ndarray  # (K, 6+n-1) true velocity
    position_d: np.ndarray
    quaternion_d: np.ndarray
    q_d: np.ndarray
    x_hat: np.ndarray  # (K, 7+n-1)
    zeta_hat: np.ndarray
    tau: np.ndarray  # (K, 6+n-1) law output
    thrust: np.ndarray  # (K, m) desired thrust [N]
    command: np.ndarray  # (K, m) driver command in [-100, 100]
    joint_torque: np.ndarray  # (K, n-1) commanded (limited) [Nm]
    actual_thrust: np.ndarray  # (K, m) what the plant's thrusters delivered [N]
    sigma: np.ndarray
    k1: np.ndarray  # (K, n) or (K, 0)
    k2: np.ndarray
    wrench_error: np.ndarray  # (K, 6)
    task_error: list  # per tick, list of SRMTP task errors
    compute_s: np.ndarray  # (K,) controller tick time
    ekf_rejected: dict

    def position_error(self) -> np.ndarray:
        """|eta_1 - eta_1,d| per tick [m]."""
        return np.linalg.norm(self.position - self.position_d, axis=1)

    def orientation_error_deg(self) -> np.ndarray:
        """Angle of R_d^T R per tick [deg] (quaternion distance, sign-free)."""
        dot = np.abs(np.sum(self.quaternion * self.quaternion_d, axis=1))
        return np.degrees(2.0 * np.arccos(np.clip(dot, -1.0, 1.0)))

    def joint_error(self) -> np.ndarray:
        return self.q - self.q_d


def run_offline(
    description: Any,
    plant_config: Any,
    controller_config: ControllerConfig,
    schedule: Any,
    duration: float,
    control_hz: float = 100.0,
    seed: int = 0,
    *,
    initial: dict | None = None,
    plant_description: Any = None,
    noise: MeasurementNoise = MeasurementNoise(),
    prepare: bool = False,
    command_delay_ticks: int = 0,
) -> OfflineResult:
    """Close the loop for `duration` seconds; see the module docstring.

    prepare: call ``Controller.prepare`` after each tick, as the controller node does in its after_tick (the
    same run, bit for bit: tests/test_controller_offline.py).

    initial: keyword arguments of Plant.reset (position, quaternion, q, zeta); default: the reference at t=0.
    plant_description: the "true" vehicle for the plant (default `description`, which the controller uses).
    """
    import plant_emulator  # the harness's plant; the controller process never imports it

    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"run_offline: duration must be > 0, got {duration!r}")
    if not (np.isfinite(control_hz) and control_hz > 0):
        raise ValueError(f"run_offline: control_hz must be > 0, got {control_hz!r}")
    if not (isinstance(command_delay_ticks, int) and command_delay_ticks >= 0):
        raise ValueError(f"run_offline: command_delay_ticks must be an int >= 0, got {command_delay_ticks!r}")
    rng = np.random.default_rng(seed)
    dt = period_s(control_hz)  # whole nanoseconds, as the rig's clocks (bus.clock)
    ctrl = Controller(description, controller_config, schedule)
    plant = plant_emulator.Plant(plant_description or description, plant_config)
    if initial is None:
        ctrl.reset(np.r_[0, 0, 0, 0, 0, 0, 1.0, np.zeros(ctrl.nq)])
        r0 = ctrl._sample(0.0)
        initial = {"position": r0.position, "quaternion": r0.quaternion, "q": r0.q}  # at rest on it
    plant.reset(**initial)
    s = plant.state
    x0 = np.concatenate([s.position, s.quaternion, s.q])
    ctrl.reset(x0, None, 0.0)

    position_mode = ctrl.position_mode
    K = int(round(duration * control_hz))
    rec = {k: [] for k in OfflineResult.__dataclass_fields__ if k not in ("task_error", "ekf_rejected")}
    task_errors = []
    queue: collections.deque = collections.deque()  # commands computed, not yet applied
    for k in range(K):
        t = k * dt
        s = plant.state
        zeta_true = np.concatenate([s.v, s.omega, s.qdot])
        meas = _measure(s, noise, rng)
        out = ctrl.tick(t, dt, meas, truth=(np.concatenate([s.position, s.quaternion, s.q]), zeta_true))
        cmd = thrust_to_command(out.thrust, ctrl.f_max)
        for name, val in (
            ("t", t), ("position", s.position), ("quaternion", s.quaternion), ("q", s.q), ("zeta", zeta_true),
            ("position_d", out.reference.position), ("quaternion_d", out.reference.quaternion),
            ("q_d", out.reference.q), ("x_hat", out.x_hat), ("zeta_hat", out.zeta_hat), ("tau", out.tau),
            ("thrust", out.thrust), ("command", cmd), ("joint_torque", out.joint_torque),
            ("actual_thrust", s.thrust), ("sigma", out.sigma), ("k1", out.k1), ("k2", out.k2),
            ("wrench_error", out.wrench_error), ("compute_s", out.compute_s),
        ):  # fmt: skip
            rec[name].append(np.array(val, dtype=float, copy=True))
        task_errors.append(out.task_error)
        # position-mode joints (2016) take the reference angles q_d, as the node's joint_reference
        queue.append((cmd, np.asarray(out.reference.q if position_mode else out.joint_torque, dtype=float)))
        if len(queue) > command_delay_ticks:
            plant.step(*queue.popleft(), dt)
        else:  # no command yet: what the plant node does without one
            plant.step(np.zeros_like(cmd), s.q.copy() if position_mode else np.zeros(ctrl.nq), dt)
        if prepare:
            ctrl.prepare((k + 1) * dt, dt)
    arrays = {k: np.array(v) for k, v in rec.items()}  # k1, k2: (K, n), or (K, 0) for laws without gains
    return OfflineResult(**arrays, task_error=task_errors, ekf_rejected=dict(ctrl.ekf.rejected))


def _measure(s, noise: MeasurementNoise, rng: np.random.Generator) -> Measurements:
    quat = np.asarray(s.quaternion, dtype=float)
    if noise.orientation_std_rad > 0:
        R = quat_to_matrix(quat) @ exp3(rng.normal(0.0, noise.orientation_std_rad, 3))
        quat = matrix_to_quat(R)
    q = np.asarray(s.q, dtype=float)
    if noise.joint_std_rad > 0:
        q = q + rng.normal(0.0, noise.joint_std_rad, q.shape)
    pos = np.asarray(s.position, dtype=float)
    if noise.position_std_m > 0:
        pos = pos + rng.normal(0.0, noise.position_std_m, 3)
    return Measurements(quaternion=quat, q=q, position=pos)
