"""Kinematics on Pinocchio: link-centre poses, body Jacobians, end Jacobians, thruster Jacobians (thesis 2.1).

The core, `update`, makes one Pinocchio pass (computeJointJacobians, or its time-variation sibling when
velocities are given) and reads the body Jacobian of each link centre from Pinocchio (getFrameJacobian at the
centre frames `vehicle.build` adds, LOCAL):

    J_i = [Rᵢᵀ, −Rᵢᵀ S(pᵢ); 0, Rᵢᵀ] · J_world · diag(support_i)     (Pinocchio LOCAL at the link centre)

and, with velocities, the link twists ν_i = J_i ζ and the body-frame derivatives of those twists at ζ̇ = 0,
a_i = J̇_i ζ (getFrameJacobianTimeVariation, LOCAL: Pinocchio's LOCAL spatial acceleration, not the classical
one). Nine small Pinocchio calls cost less than the numpy products that build the same stack from the world
Jacobian (docs/performance.md).
Public functions take and return the thesis's order (ζ = [v, ω, q̇], q₁..q₈); Pinocchio's order stays inside.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .model import NV, Data, Model, check_state, v_to_pin, x_to_pin

# S(p) = (p @ _E3).reshape(..., 3, 3): the skew matrix is linear in p, one matmul for a whole batch
_E3 = np.zeros((3, 9))
for _k, (_i, _j, _sgn) in enumerate([(0, 1, -1), (0, 2, 1), (1, 2, -1), (1, 0, 1), (2, 0, -1), (2, 1, 1)]):
    _E3[(2, 1, 0, 2, 1, 0)[_k], 3 * _i + _j] = _sgn


_frame_jacobian, _frame_jacobian_dot = pin.getFrameJacobian, pin.getFrameJacobianTimeVariation
_LOCAL, _frame_placement = pin.LOCAL, pin.updateFramePlacement


def _skew(p: np.ndarray) -> np.ndarray:
    return (p @ _E3).reshape(p.shape[:-1] + (3, 3))


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (..., 3) arrays (cheaper than np.cross for small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def update(model: Model, data: Data, xp: np.ndarray, vp: np.ndarray | None = None, poses: bool = True):
    """Kinematics in Pinocchio order (x_pin, ζ_pin). Fills data.J (9,6,14 body Jacobians of the link centres,
    Pinocchio columns: pin.getFrameJacobian LOCAL at the centre frames), data.R, data.p (link centres, world;
    None when poses=False) and, when vp is given, data.nu (9,6) twists; returns a (9,6) = J̇ζ (LOCAL spatial
    acceleration at ζ̇ = 0, pin.getFrameJacobianTimeVariation) when vp is given, else None."""
    pm, pd = model.pin, data.pin
    frames = model.centre_frames
    if vp is None:
        pin.computeJointJacobians(pm, pd, xp)
    else:
        pin.computeJointJacobiansTimeVariation(pm, pd, xp, vp)
    J = np.array([_frame_jacobian(pm, pd, f, _LOCAL) for f in frames])
    data.J = J
    if poses:
        oMi = pd.oMi
        H = np.array([oMi[j].homogeneous for j in model.joint_list])
        R = H[:, :3, :3]
        data.R, data.p = R, H[:, :3, 3] + R[:, :, 0] * model.centre_offset_col
    else:
        data.R = data.p = None  # type: ignore[assignment]  # not computed this pass (poses=False)
    if vp is None:
        return None
    data.nu = J @ vp
    return np.array([_frame_jacobian_dot(pm, pd, f, _LOCAL) for f in frames]) @ vp


def centre_jacobians(model: Model, data: Data, xp: np.ndarray, links: tuple[int, ...]) -> np.ndarray:
    """(k, 6, 14) body Jacobians (LOCAL, Pinocchio columns) of the centres of `links` (0-based) only: one
    pin.computeJointJacobians and k pin.getFrameJacobian (what a caller needing a few links pays)."""
    pm, pd = model.pin, data.pin
    pin.computeJointJacobians(pm, pd, xp)
    frames = model.centre_frames
    return np.array([_frame_jacobian(pm, pd, frames[i], _LOCAL) for i in links])


def centre_poses(model: Model, data: Data, links: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """World positions (k, 3) and rotations (k, 3, 3) of the centres of `links` (0-based) from the last
    `update` or `centre_jacobians` (pin.updateFramePlacement of the centre frames)."""
    pm, pd, frames = model.pin, data.pin, model.centre_frames
    H = np.array([_frame_placement(pm, pd, frames[i]).homogeneous for i in links])
    return H[:, :3, 3], H[:, :3, :3]


def _columns(model: Model, J: np.ndarray) -> np.ndarray:
    """Pinocchio dof columns → thesis columns."""
    return J if model.identity_order else J[..., model.v_inv]


def link_poses(model: Model, data: Data, x) -> tuple[np.ndarray, np.ndarray]:
    """World positions (9, 3) of the link centres and rotations (9, 3, 3) link → world, link 1 first."""
    x, _ = check_state(x)
    update(model, data, x_to_pin(model, x))
    return data.p.copy(), data.R.copy()


def link_jacobians(model: Model, data: Data, x) -> np.ndarray:
    """(9, 6, 14) body Jacobians of the link centres: ν_i = J_i ζ, ν_i = [v; ω] in link i's frame."""
    x, _ = check_state(x)
    update(model, data, x_to_pin(model, x))
    return _columns(model, data.J).copy()


def link_twists(model: Model, data: Data, x, zeta) -> np.ndarray:
    """(9, 6) body twists ν_i = [v; ω] of the link centres (link frames)."""
    x, zeta = check_state(x, zeta)
    update(model, data, x_to_pin(model, x), v_to_pin(model, zeta))
    return data.nu.copy()


def _shift(J: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Body Jacobian of a frame offset by s (same orientation) from the frame of J: v' = v − S(s) ω."""
    out = J.copy()
    out[:3] -= _skew(s) @ J[3:]
    return out


def _end_offset(model: Model, front: bool) -> np.ndarray:
    links = model.description.links
    return np.array([links[-1].length_m / 2, 0, 0]) if front else np.array([-links[0].length_m / 2, 0, 0])


def front_end_jacobian(model: Model, data: Data, x) -> np.ndarray:
    """(6, 14) body Jacobian of the front end (the front tip of link 9, axes of link 9): J_cf of (2.13)."""
    J = link_jacobians(model, data, x)
    return _shift(J[-1], _end_offset(model, True))


def back_end_jacobian(model: Model, data: Data, x) -> np.ndarray:
    """(6, 14) body Jacobian of the back end (the back tip of link 1, axes of link 1), used in (7.29)."""
    J = link_jacobians(model, data, x)
    return _shift(J[0], _end_offset(model, False))


def end_poses(model: Model, data: Data, x):
    """((p_front, R_front), (p_back, R_back)): world poses of the front tip of link 9, back tip of link 1."""
    p, R = link_poses(model, data, x)
    pf = p[-1] + R[-1] @ _end_offset(model, True)
    pb = p[0] + R[0] @ _end_offset(model, False)
    return (pf, R[-1].copy()), (pb, R[0].copy())


def thruster_jacobian_pin(model: Model, data: Data) -> np.ndarray:
    """(14, m) in Pinocchio order from the last `update`: column k = J_{link k}ᵀ [d_k; s_k × d_k]."""
    return np.einsum("kji,kj->ik", data.J[model.thruster_link], model.thruster_wrench)


def thruster_jacobian(model: Model, data: Data, x) -> np.ndarray:
    """B(q) (14 × m): the generalized force per newton of each thruster, its force acting at its point on its
    link (the physical coupling that (2.2) leaves out). Rows in the thesis's order."""
    x, _ = check_state(x)
    update(model, data, x_to_pin(model, x))
    B = thruster_jacobian_pin(model, data)
    return B if model.identity_order else B[model.v_inv]


def thrust_matrix(model: Model, data: Data, x) -> np.ndarray:
    """T(q) (6 × m) of (2.2): thrusts → base wrench [force; moment] in the base body frame."""
    return thruster_jacobian(model, data, x)[:6].copy()


def link_velocities_world(model: Model, data: Data) -> tuple[np.ndarray, np.ndarray]:
    """World-frame linear velocities (9, 3) of the link centres and angular velocities (9, 3), from the last
    `update` made with velocities."""
    v = np.einsum("nij,nj->ni", data.R, data.nu[:, :3])
    w = np.einsum("nij,nj->ni", data.R, data.nu[:, 3:])
    return v, w


__all__ = [
    "NV", "back_end_jacobian", "cross", "end_poses", "front_end_jacobian", "link_jacobians", "link_poses",
    "link_twists", "link_velocities_world", "thrust_matrix", "thruster_jacobian", "update",
]  # fmt: skip
