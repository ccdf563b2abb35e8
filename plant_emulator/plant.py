"""The plant: the robot and the water, stepped in fixed time. Pure logic, no Zenoh.

    plant = Plant(vehicle.eelume_2020(), PlantConfig.profile("lab"))
    plant.reset(position=(0, 0, -1), q=c_shape)
    plant.step(thruster_commands, joint_inputs, dt=0.01)
    plant.state, plant.link_poses()     # or link_states() for velocities too
    plant.prepare()                      # optional, before the next command is known (lockstep after_tick)

A step holds the commands over dt (zero-order hold, like the lockstep rig), cuts dt into integrator steps of
at most `config.step_s`, and per integrator step advances the actuators first and then the body with
`config.integrator`. Inside the step the thrust follows the thruster lag exactly (f_ss + (f₀ − f_ss)e^{−s/T},
meeting the actuator's own start and end values), the 2020 joints apply the (limited, delayed) torque
held over the step, and the 2016 joints' P controller is evaluated inside the right-hand side.
The state is kept in Pinocchio's order; `state` and `link_states()` convert to the thesis's order.

The first right-hand-side evaluation of a step is split (the thrust enters h linearly, (2.1)-(2.2)): the
command-free part at the current (x, v), i.e. M(q) (Cholesky-factored), the bias h₀ = C ζ + D ζ + g without
thrust and B(q) (14 × m), and the command's part, v̇ = M⁻¹(τ_q + B f − h₀). `prepare()` evaluates the first
part ahead (the rig calls it while the rest of the tick's chain runs); `step` always takes the same path,
using the prepared terms when they were computed at the current state (a reset, a new current or any step
discards them) and computing them itself otherwise, so a run with prepare() is bit-identical to one without
(tests/test_plant_prepare.py). The 2016 servo torque depends on the reference (the command) and stays in
the second part; only the first integrator substep of a step can use the prepared terms.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dpotrf, dpotrs

import vehicle
from vehicle.dynamics import solve_spd, terms_pin
from vehicle.kinematics import link_velocities_world, update
from vehicle.model import NV

from .actuators import COMMAND_LIMIT, JointTorqueActuator, ThrusterBank, joint_servo_torque, servo_torque
from .config import PlantConfig
from .integrator import INTEGRATORS, substeps

_add_reduce = np.add.reduce


@dataclass(frozen=True)
class PlantState:
    """The plant's state at time t (thesis order; quaternion [x, y, z, w] of the base link, body → world)."""

    t: float
    position: np.ndarray  # (3,) base-link centre, world [m]
    quaternion: np.ndarray  # (4,)
    q: np.ndarray  # (8,) joint angles [rad]
    v: np.ndarray  # (3,) base linear velocity, base frame [m/s]
    omega: np.ndarray  # (3,) base angular velocity, base frame [rad/s]
    qdot: np.ndarray  # (8,) [rad/s]
    thrust: np.ndarray  # (m,) actual thrust at t [N]
    joint_torque: np.ndarray  # (8,) actual joint torque [Nm]

    @property
    def x(self) -> np.ndarray:
        return np.concatenate([self.position, self.quaternion, self.q])

    @property
    def zeta(self) -> np.ndarray:
        return np.concatenate([self.v, self.omega, self.qdot])


@dataclass(frozen=True)
class LinkStates:
    """Per link (link 1 first): centre position (9,3), rotation link → world (9,3,3), world-frame linear
    velocity of the centre (9,3) and world-frame angular velocity (9,3)."""

    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    omega: np.ndarray


class _Prepared(NamedTuple):
    """The command-free part of a first stage, and the state (the very arrays) it was computed at."""

    xp: np.ndarray
    vp: np.ndarray
    current: np.ndarray | None
    chol: np.ndarray  # upper Cholesky factor of M (LAPACK dpotrf)
    h0: np.ndarray  # bias without thrust (Pinocchio order)
    B: np.ndarray  # (14, m) generalized force per newton of each thruster (Pinocchio order)


def _input(name: str, value, n: int) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{name}: expected shape ({n},), got {np.shape(value)}")
    if not math.isfinite(_add_reduce(a)):  # one C call; a NaN or inf anywhere makes the sum non-finite
        raise ValueError(f"{name}: non-finite value in {a.tolist()}")
    return a


class Plant:
    """One emulated robot in the water. `description`: a vehicle.Description; `config`: a PlantConfig."""

    def __init__(self, description: vehicle.Description, config: PlantConfig | None = None):
        if not isinstance(description, vehicle.Description):
            raise ValueError(f"description: expected a vehicle.Description, got {type(description).__name__}")
        config = PlantConfig() if config is None else config
        if not isinstance(config, PlantConfig):
            raise ValueError(f"config: expected a PlantConfig, got {type(config).__name__}")
        self.description, self.config = description, config
        self.model = vehicle.build(description, config.hydro())
        self.data = vehicle.Data(self.model)
        self.m, self.n_joints = description.n_thrusters, description.n_joints
        self.thruster_params = config.thruster_params(description)
        self.thrusters = ThrusterBank(self.thruster_params, self.m)
        self.position_joints = description.joint_mode == "position"
        self.joint_params = config.joint_params(description)
        self.servo_params = config.servo_params(description)
        self.joints = JointTorqueActuator(self.joint_params, self.n_joints)
        self._step = INTEGRATORS[config.integrator]
        self._current = np.array(config.current_m_s, dtype=float) if any(config.current_m_s) else None
        self._jperm = self.model.v_perm[6:] - 6  # joint (thesis index) for each Pinocchio joint dof
        self._integrate = functools.partial(pin.integrate, self.model.pin)
        # B(q) = Σ J_linkᵀ wrench: (14, 54) stacked body Jacobians times this (54, m) map (link, wrench row)
        tmap = self.model.thruster_select[:, None, :] * self.model.thruster_wrench.T[None, :, :]
        self._thrust_map = tmap.reshape(-1, self.m)
        self._thrust_map.setflags(write=False)
        # a private copy of the Pinocchio model with one frame at each link centre, for link_poses()
        self._pose_model = pin.Model(self.model.pin)
        centre = [pin.SE3(np.eye(3), np.array([off, 0.0, 0.0])) for off in self.model.centre_offset]
        self._pose_frames = tuple(
            self._pose_model.addFrame(pin.Frame(f"link{i + 1}_centre", j, c, pin.FrameType.OP_FRAME))
            for i, (j, c) in enumerate(zip(self.model.joint_list, centre, strict=True))
        )
        self._pose_data = self._pose_model.createData()
        self._prepared: _Prepared | None = None
        self.saturation_count = 0
        self.reset()

    # ------------------------------------------------------------------------------------------ state
    def reset(self, position=(0.0, 0.0, -1.0), quaternion=(0.0, 0.0, 0.0, 1.0), q=None, zeta=None, t=0.0):
        """Put the robot at rest (or at ζ) at the given pose and time; actuators back to zero."""
        x = vehicle.configuration(position, quaternion, q)
        zeta = np.zeros(vehicle.NV) if zeta is None else _input("zeta", zeta, vehicle.NV)
        if not (isinstance(t, (int, float)) and math.isfinite(t)):
            raise ValueError(f"t: expected a finite time [s], got {t!r}")
        self._xp = vehicle.model.x_to_pin(self.model, x).copy()
        self._vp = vehicle.model.v_to_pin(self.model, zeta).copy()
        self.t = float(t)
        self.thrusters.reset()
        self.joints.reset()
        self._tau_pin = np.zeros(vehicle.NV)  # joint torques held over the step (Pinocchio order)
        self._q_ref_pin = self._xp[7:].copy()  # 2016: hold the initial shape until told otherwise
        self.saturation_count = 0
        self._prepared = None

    def set_current(self, current_m_s) -> None:
        """Change the water current (inertial frame, m/s), e.g. from a schedule."""
        c = _input("current_m_s", current_m_s, 3)
        self._current = c if np.any(c) else None
        self._prepared = None

    @property
    def state(self) -> PlantState:
        x = vehicle.model.x_from_pin(self.model, self._xp)
        z = vehicle.model.v_from_pin(self.model, self._vp)
        return PlantState(
            t=self.t, position=x[:3].copy(), quaternion=x[3:7].copy(), q=x[7:].copy(), v=z[:3].copy(),
            omega=z[3:6].copy(), qdot=z[6:].copy(), thrust=self.thrusters.thrust.copy(),
            joint_torque=self._joint_torque_now(),
        )  # fmt: skip

    def _joint_torque_now(self) -> np.ndarray:
        if self.position_joints:
            tau_pin = joint_servo_torque(self._q_ref_pin, self._xp[7:], self._vp[6:], self.servo_params)
            out = np.zeros(self.n_joints)
            out[self._jperm] = tau_pin
            return out
        return self.joints.applied.copy()

    def link_states(self) -> LinkStates:
        """World pose and velocity of each of the 9 link centres."""
        update(self.model, self.data, self._xp, self._vp)
        v, w = link_velocities_world(self.model, self.data)
        return LinkStates(self.data.p.copy(), self.data.R.copy(), v, w)

    def link_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions (9, 3) of the 9 link centres and their orientations (9, 4) [x, y, z, w], w >= 0
        (link → world), link 1 first: what link_states() gives, without the Jacobians and velocities. One
        forward kinematics pass on the private pose model, each centre frame read as position + quaternion
        (pin.SE3ToXYZQUAT: Eigen's matrix → quaternion, Shepperd's branch choice)."""
        pm, pd = self._pose_model, self._pose_data
        pin.forwardKinematics(pm, pd, self._xp)
        pq = np.array([pin.SE3ToXYZQUAT(pin.updateFramePlacement(pm, pd, f)) for f in self._pose_frames])
        quat = pq[:, 3:]
        np.negative(quat, out=quat, where=quat[:, 3:] < 0.0)
        return pq[:, :3], quat

    def kinetic_energy(self) -> float:
        """½ζᵀM(q)ζ with this plant's own M (rigid plus, when on, added mass) [J]."""
        M, _ = terms_pin(self.model, self.data, self._xp, self._vp)
        return 0.5 * float(self._vp @ M @ self._vp)

    # ------------------------------------------------------------------------------------------- step
    def prepare(self) -> None:
        """Evaluate now what the next step's first right-hand-side evaluation needs that no command changes:
        M (factored), h₀ and B at the current state (module docstring). Optional, and without effect on the
        results: a step after prepare() is bit-identical to one without; the terms are dropped at any state
        change (reset, set_current, step)."""
        self._prepared = _Prepared(self._xp, self._vp, self._current, *self._command_free_terms())

    def _command_free_terms(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(chol(M), h₀, B) at the current state, Pinocchio order: M ζ̇ + h₀ = τ + B f."""
        M, h0 = terms_pin(self.model, self.data, self._xp, self._vp, self._current)
        B = self.data.J.reshape(-1, NV).T @ self._thrust_map
        chol, info = dpotrf(M)
        if info != 0:
            raise ValueError(f"mass matrix: not positive definite (LAPACK info {info})")
        return chol, h0, B

    def _start_terms(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The prepared terms if they were computed at the current state (the same arrays), else new ones;
        either way they are used once."""
        p, self._prepared = self._prepared, None
        if p is not None and p.xp is self._xp and p.vp is self._vp and p.current is self._current:
            return p.chol, p.h0, p.B
        return self._command_free_terms()

    def step(self, thruster_commands, joint_inputs, dt: float) -> None:
        """Advance by dt [s] with thruster commands (m,) in [−100, 100] (out-of-range values are clipped and
        counted in `saturation_count`) and joint inputs (8,): torques [Nm] for torque joints (2020), angle
        references [rad] for position joints (2016). Read the result from `state` / `link_states()`."""
        u = _input("thruster_commands", thruster_commands, self.m)
        joint_in = _input("joint_inputs", joint_inputs, self.n_joints)
        if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: expected a finite step > 0 s, got {dt!r}")
        if u.max() > COMMAND_LIMIT or u.min() < -COMMAND_LIMIT:
            over = np.abs(u) > COMMAND_LIMIT
            self.saturation_count += int(over.sum())
            u = np.clip(u, -COMMAND_LIMIT, COMMAND_LIMIT)
        if self.position_joints:
            self._q_ref_pin = joint_in[self._jperm]
        n, h = substeps(float(dt), self.config.step_s)
        for _ in range(n):
            self._substep(u, joint_in, h)

    def _thrust_profile(self, u: np.ndarray, h: float):
        """(f0, target, T or None): the thrust over the coming step, f(s) = target + (f0 − target)e^{−s/T},
        the first-order lag's exact solution, with `target` solved from the actuator's own start and end
        values (f1 = target + (f0 − target) e^{−h/T}), so the profile meets the actuator at both ends."""
        f0 = self.thrusters.thrust
        f1 = self.thrusters.advance(u, h)
        p = self.thruster_params
        if p.ideal or p.tau_s <= 0.0:
            return f1, f1, None
        e = math.exp(-h / p.tau_s)
        return f0, (f1 - e * f0) / (1.0 - e), p.tau_s

    def _substep(self, u: np.ndarray, joint_in: np.ndarray, h: float) -> None:
        f0, target, tau = self._thrust_profile(u, h)
        if not self.position_joints:
            self._tau_pin[6:] = self.joints.advance(joint_in, h)[self._jperm]
        t0 = self.t
        model, data, current, servo = self.model, self.data, self._current, self.servo_params
        tau_pin, q_ref = self._tau_pin, self._q_ref_pin
        position_joints = self.position_joints
        if tau is None:
            thrust_at = None
        else:
            diff, exp = f0 - target, math.exp

            def thrust_at(s: float) -> np.ndarray:
                return target + diff * exp(-s / tau)

        def acc(t, xp, vp):
            thrust = target if tau is None else thrust_at(t - t0)
            M, hb = terms_pin(model, data, xp, vp, current, True, thrust)
            if position_joints:
                tau_pin[6:] = servo_torque(q_ref, xp[7:], vp[6:], servo)
            return solve_spd(M, tau_pin - hb)

        # first stage: the command-free terms (prepared, or now), then only the command's part
        chol, h0, B = self._start_terms()
        if position_joints:
            tau_pin[6:] = servo_torque(q_ref, self._xp[7:], self._vp[6:], servo)
        a0, info = dpotrs(chol, tau_pin + B @ (target if tau is None else thrust_at(0.0)) - h0)
        if info != 0:
            raise ValueError(f"first stage: LAPACK dpotrs failed (info {info})")
        self._xp, self._vp = self._step(acc, self._integrate, t0, self._xp, self._vp, h, a0=a0)
        self.t = t0 + h
