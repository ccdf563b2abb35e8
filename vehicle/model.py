"""The Pinocchio model of a description, built programmatically (no URDF), and its workspace.

Tree: a free-flyer root joint whose frame is the base link's centre; links as cylinders
(Ixx = m r²/2, Iyy = Izz = m(3r² + L²)/12 about the centre of gravity). Joint i sits at the front end of
link i.
For base link 5 the tree branches both ways: joints 5-8 go forward, joints 4-1 go backward, each a revolute
joint about the *negated* axis (RevoluteUnaligned), so q_i keeps its meaning "link i+1 relative to link i"
(ARCHITECTURE.md, Conventions). Pinocchio then orders the joints [5, 6, 7, 8, 4, 3, 2, 1]; the public API of
`vehicle` always speaks the thesis's order (x: 15, ζ: 14 per (2.3)), and `Model` holds the permutations.

Pinocchio's gravity is zero: restoring forces are per link in `vehicle.dynamics` (weight at the centre of
gravity, buoyancy at the centre of buoyancy).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .description import Description
from .hydro import DragCoefficients, Hydro, added_mass_matrices, drag_coefficients

NQ, NV = 15, 14


@dataclass(frozen=True, eq=False)
class Model:
    """A built vehicle: the Pinocchio model plus per-link constant arrays. Immutable by convention
    (arrays are read-only)."""

    description: Description
    hydro: Hydro
    pin: pin.Model
    joint_ids: np.ndarray  # (9,) Pinocchio joint id carrying each link (link 1 first)
    centre_offset: np.ndarray  # (9,) x of the link centre in its joint frame
    support: np.ndarray  # (9, 14) 1.0 where a (Pinocchio-order) dof moves the link
    inertia_rb: np.ndarray  # (9, 6, 6) rigid-body spatial inertia at the link centre, link frame
    inertia: np.ndarray  # (9, 6, 6) rigid + added mass (what enters M and the Kirchhoff terms)
    drag: DragCoefficients
    weight: np.ndarray  # (9,) m g, or zeros when restoring is off
    buoyancy: np.ndarray  # (9,) buoyancy_factor m g, or zeros
    cg: np.ndarray  # (9, 3) centre of gravity in the link frame
    restoring_map: np.ndarray  # (9, 6, 3): restoring wrench = restoring_map @ (Rᵀ e_z)
    thruster_link: np.ndarray  # (m,) 0-based link index
    thruster_wrench: np.ndarray  # (m, 6) wrench per newton at the link centre, link frame
    thruster_select: np.ndarray  # (9, m) 1 where thruster k is on link i
    thrust_map: np.ndarray  # (54, m): stacked link wrenches (link, wrench row) per newton of each thruster
    x_perm: np.ndarray  # (15,) x_pin = x[x_perm]
    x_inv: np.ndarray  # (15,) x = x_pin[x_inv]
    v_perm: np.ndarray  # (14,) zeta_pin = zeta[v_perm]
    v_inv: np.ndarray  # (14,) zeta = zeta_pin[v_inv]
    identity_order: bool
    centre_offset_col: np.ndarray  # (9, 1) the same shaped for broadcasting
    support_b: np.ndarray  # (9, 1, 14)
    support_T: np.ndarray  # (14, 9)
    joint_list: tuple[int, ...]  # joint_ids as Python ints (Pinocchio's vectors refuse numpy integers)
    centre_frames: tuple[int, ...]  # Pinocchio frame id of each link centre (link 1 first)
    restoring_active: bool  # some link's restoring wrench can be non-zero (not the neutral ideal profile)

    @property
    def n_links(self) -> int:
        return len(self.joint_ids)

    @property
    def n_thrusters(self) -> int:
        return len(self.thruster_link)

    @property
    def base_link(self) -> int:
        return self.description.base_link


class Data:
    """Mutable workspace for one Model: the Pinocchio Data and the last kinematics (link-centre poses, body
    Jacobian stack, link twists) so a caller can read link states without recomputing them."""

    def __init__(self, model: Model):
        self.pin = model.pin.createData()
        self.R = np.zeros((model.n_links, 3, 3))
        self.p = np.zeros((model.n_links, 3))
        self.J = np.zeros((model.n_links, 6, NV))  # Pinocchio column order
        self.nu = np.zeros((model.n_links, 6))


def _cylinder(link, cg_offset_m: float, centre_offset: float) -> pin.Inertia:
    m, r, length = link.mass_kg, link.radius_m, link.length_m
    inertia_cg = np.diag(
        [m * r * r / 2, m * (3 * r * r + length * length) / 12, m * (3 * r * r + length**2) / 12]
    )
    return pin.Inertia(m, np.array([centre_offset, 0.0, -cg_offset_m]), inertia_cg)


def _axis(name: str, sign: float) -> np.ndarray:
    return sign * (np.array([0.0, 1.0, 0.0]) if name == "y" else np.array([0.0, 0.0, 1.0]))


def build(description: Description, hydro: Hydro | None = None) -> Model:
    """Build the Model of `description` with hydrodynamic parameters `hydro` (default: Table 2.1, all on)."""
    hydro = Hydro() if hydro is None else hydro
    if not isinstance(description, Description):
        raise ValueError(f"description: expected a vehicle.Description, got {type(description).__name__}")
    links, n = description.links, description.n_links
    base = description.base_link - 1  # 0-based
    cg_off = hydro.cg_offset_m if hydro.restoring else 0.0
    model = pin.Model()
    model.gravity = pin.Motion.Zero()
    joint_ids = np.zeros(n, dtype=int)
    offset = np.zeros(n)
    joint_of_dof: list[int] = []  # thesis joint index (0-based) per Pinocchio joint dof, in order

    jid = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), f"link{base + 1}_free_flyer")
    model.appendBodyToJoint(jid, _cylinder(links[base], cg_off, 0.0), pin.SE3.Identity())
    joint_ids[base] = jid
    # forward: joint j joins link j (parent) and link j+1 (child), at the front end of link j
    parent = jid
    for j in range(base, n - 1):
        x_joint = offset[j] + links[j].length_m / 2
        axis = description.joint_axes[j]
        jm = pin.JointModelRY() if axis == "y" else pin.JointModelRZ()
        parent = model.addJoint(parent, jm, pin.SE3(np.eye(3), np.array([x_joint, 0, 0])), f"joint{j + 1}")
        offset[j + 1] = links[j + 1].length_m / 2
        model.appendBodyToJoint(parent, _cylinder(links[j + 1], cg_off, offset[j + 1]), pin.SE3.Identity())
        joint_ids[j + 1] = parent
        joint_of_dof.append(j)
    # backward: joint j, child link j, at the back end of link j+1, about the negated axis
    parent = jid
    for j in range(base - 1, -1, -1):
        x_joint = offset[j + 1] - links[j + 1].length_m / 2
        jm = pin.JointModelRevoluteUnaligned(_axis(description.joint_axes[j], -1.0))
        parent = model.addJoint(parent, jm, pin.SE3(np.eye(3), np.array([x_joint, 0, 0])), f"joint{j + 1}")
        offset[j] = -links[j].length_m / 2
        model.appendBodyToJoint(parent, _cylinder(links[j], cg_off, offset[j]), pin.SE3.Identity())
        joint_ids[j] = parent
        joint_of_dof.append(j)

    # permutations between the thesis's order and Pinocchio's
    v_perm = np.array(list(range(6)) + [6 + j for j in joint_of_dof])
    v_inv = np.argsort(v_perm)
    x_perm = np.array(list(range(7)) + [7 + j for j in joint_of_dof])
    x_inv = np.argsort(x_perm)

    support = np.zeros((n, NV))
    for i in range(n):
        for k in model.supports[int(joint_ids[i])]:
            if k == 0:
                continue
            jmodel = model.joints[k]
            support[i, jmodel.idx_v : jmodel.idx_v + jmodel.nv] = 1.0

    # per-link constants in each link frame at its centre
    inertia_rb = np.stack([_cylinder(link, cg_off, 0.0).matrix() for link in links])
    lengths = [link.length_m for link in links]
    radii = [link.radius_m for link in links]
    inertia = inertia_rb + added_mass_matrices(lengths, radii, hydro)
    masses = np.array([link.mass_kg for link in links])
    on = 1.0 if hydro.restoring else 0.0
    weight = on * masses * hydro.g_m_s2
    buoyancy = on * hydro.buoyancy_factor * masses * hydro.g_m_s2
    cg = np.zeros((n, 3))
    cg[:, 2] = -cg_off
    restoring_map = np.zeros((n, 6, 3))
    restoring_map[:, :3, :] = (buoyancy - weight)[:, None, None] * np.eye(3)
    restoring_map[:, 3:, :] = [-w * np.cross(c, np.eye(3)).T for w, c in zip(weight, cg, strict=True)]

    m = description.n_thrusters
    t_link = np.array([th.link - 1 for th in description.thrusters], dtype=int)
    t_wrench = np.zeros((m, 6))
    t_select = np.zeros((n, m))
    for k, th in enumerate(description.thrusters):
        d = np.array(th.direction, dtype=float)
        t_wrench[k, :3] = d
        t_wrench[k, 3:] = np.cross([th.position_m, 0.0, 0.0], d)
        t_select[th.link - 1, k] = 1.0

    arrays = dict(
        joint_ids=joint_ids, centre_offset=offset, support=support, inertia_rb=inertia_rb, inertia=inertia,
        weight=weight, buoyancy=buoyancy, cg=cg, restoring_map=restoring_map, thruster_link=t_link,
        thruster_wrench=t_wrench,
        thruster_select=t_select, thrust_map=(t_select[:, None, :] * t_wrench.T[None, :, :]).reshape(-1, m),
        x_perm=x_perm, x_inv=x_inv, v_perm=v_perm, v_inv=v_inv,
        centre_offset_col=offset[:, None].copy(), support_b=support[:, None, :].copy(),
        support_T=np.ascontiguousarray(support.T),
    )  # fmt: skip
    for a in arrays.values():
        a.setflags(write=False)
    drag = drag_coefficients(lengths, radii, hydro)
    # one operational frame at each link centre: pin.getFrameJacobian gives the body Jacobians of (2.1)
    frames = tuple(
        model.addFrame(
            pin.Frame(
                f"link{i + 1}_centre",
                int(j),
                pin.SE3(np.eye(3), np.array([off, 0.0, 0.0])),
                pin.FrameType.OP_FRAME,
            )
        )
        for i, (j, off) in enumerate(zip(joint_ids, offset, strict=True))
    )
    return Model(
        description=description, hydro=hydro, pin=model, drag=drag,
        identity_order=bool(np.all(v_perm == np.arange(NV))), joint_list=tuple(int(j) for j in joint_ids),
        centre_frames=frames, restoring_active=bool(hydro.restoring and np.any(restoring_map)),
        **arrays,
    )  # fmt: skip


def neutral(model: Model | None = None) -> np.ndarray:
    """The straight robot with its base at the origin, level: x = [0 0 0, 0 0 0 1, 0 x 8]."""
    x = np.zeros(NQ)
    x[6] = 1.0
    return x


def configuration(position=(0.0, 0.0, 0.0), quaternion=(0.0, 0.0, 0.0, 1.0), q=None) -> np.ndarray:
    """x = [η₁, quaternion [x, y, z, w] (normalised), q (8)], validated (ValueError names the argument)."""
    pos = _vector("position", position, 3)
    quat = _vector("quaternion", quaternion, 4)
    norm = float(np.linalg.norm(quat))
    if not 0.5 < norm < 2.0:
        raise ValueError(f"quaternion: expected a unit quaternion [x, y, z, w], got norm {norm:.3g}")
    q = np.zeros(NQ - 7) if q is None else _vector("q", q, NQ - 7)
    return np.concatenate([pos, quat / norm, q])


def _vector(name: str, value, n: int) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{name}: expected shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: non-finite value in {a.tolist()}")
    return a


def check_state(x, zeta=None) -> tuple[np.ndarray, np.ndarray | None]:
    """Validate x (15) and ζ (14): shape and finiteness, ValueError naming the argument."""
    x = _vector("x", x, NQ)
    return x, (None if zeta is None else _vector("zeta", zeta, NV))


def x_to_pin(model: Model, x: np.ndarray) -> np.ndarray:
    return x if model.identity_order else x[model.x_perm]


def x_from_pin(model: Model, xp: np.ndarray) -> np.ndarray:
    return xp if model.identity_order else xp[model.x_inv]


def v_to_pin(model: Model, v: np.ndarray) -> np.ndarray:
    return v if model.identity_order else v[model.v_perm]


def v_from_pin(model: Model, vp: np.ndarray) -> np.ndarray:
    return vp if model.identity_order else vp[model.v_inv]


def integrate(model: Model, x, dx) -> np.ndarray:
    """x ⊕ dx: position and joints added, the base orientation integrated on SO(3) (pin.integrate, LOCAL)."""
    x, dx = check_state(x, dx)
    return x_from_pin(model, pin.integrate(model.pin, x_to_pin(model, x), v_to_pin(model, dx)))
