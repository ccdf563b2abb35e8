"""The one interface every control law implements (thesis Ch. 3-7), and what a law is given each tick.

Usage (the controller node and the tests all go through this)::

    from controller import laws
    law = laws.make("gsta_adaptive", "table_6_1")            # a preset key, a Preset, a params dataclass,
    law = laws.make("pid", {"kp": 20.0, "kd": 0.4, "ki": 0.1})  # or a mapping (scenario `[controller.law]`)
    law = laws.make("fl", "section_7_4_2_fl", model=(vehicle_model, vehicle_data))  # model-based laws
    law.reset()
    out = law.update(t, dt, err)      # -> LawOutput(tau (n,), sigma (n,), k1 (n,)|(0,), k2 (n,)|(0,))

`name` is one of NAMES: "sta_adaptive" (3.1)-(3.3), (3.28); "gsta" (4.1)-(4.2), (4.11), (4.37);
"gsta_adaptive" (6.7)-(6.9), (6.51); "smc" (7.20) + Remark 7.5; "pid" (5.1), (5.4), (7.30); "fl" (7.31).
`n` is the number of controlled coordinates (14 = 6 base + 8 joints for the Eelume); a params field may be a
scalar (broadcast) or a length-n tuple. `model` is the *nominal* model for the model-based terms (3.17),
(4.37), (7.20), (7.31): either a `(vehicle.Model, vehicle.Data)` pair (wrapped in `VehicleModel`, using
vehicle.mass_matrix / vehicle.bias with M zeta_dot + h = tau) or any object with the `NominalModel` methods.

Each law is element-wise over the n coordinates, holds its own state (integrators, adaptive gains), and is
vectorised (no Python loop over coordinates). `update` is called once per control tick with dt > 0 the time
since the previous call; states are integrated with explicit Euler over dt.

The sliding surface is a law parameter `surface` (see controller.surfaces):
  "quaternion"  (3.5)/(4.6): sigma = xi_tilde + T(p_tilde) (zeta - zeta_d)
  "hosmo"       (3.15)/(4.35): sigma = (x1_hat - x1_d) + (x2_hat - x1_d_dot), Euler angles, with err.hosmo
  "virtual"     (6.43): sigma = zeta - zeta_r, zeta_r = zeta_d - Lambda xi_tilde,
                Lambda = diag(K_p R_I^B, sgn(eta_tilde) K_o, K_q)  (surface_kp, _kq, _ko; K_o = 1 in (6.43))
  "srmtp"       (7.7): sigma = zeta - zeta_r with zeta_r from SRMTP (7.6) in err.zeta_r
When a law needs d/dt zeta_r (7.30, 7.31) and err.zeta_r_dot is None, the law differentiates zeta_r over dt.

Conventions (docs/ARCHITECTURE.md): zeta = [v, omega, qdot] in the base body frame; tau = [base force, base
moment] in the base body frame, then joint torques; quaternions [x, y, z, w].
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, NamedTuple, Protocol

import numpy as np

from vehicle.so3 import is_finite

NAMES = ("sta_adaptive", "gsta", "gsta_adaptive", "smc", "pid", "fl")
SURFACES = ("quaternion", "hosmo", "virtual", "srmtp")
_EMPTY = np.empty(0)
_EMPTY.flags.writeable = False


class HosmoTerms(NamedTuple):
    """What the HOSMO surfaces (3.15)/(4.35) and inputs (3.17)/(4.37) need, all (n,) unless noted.

    x1_hat, x2_hat, x3_hat: HOSMO estimates of xi_e, J_e zeta, and the unknown acceleration F (3.10);
    z1, z2: the HOSMO correction terms (3.11) at this tick (controller.hosmo.Hosmo.update returns them);
    x1_d, x1_d_dot, x1_d_ddot: reference xi_e,d and its first two time derivatives (Euler angles);
    je_inv: (n, n) J_e(eta_2)^-1 of (2.11) at the current estimate (controller.surfaces.je_inverse).
    """

    x1_hat: np.ndarray
    x2_hat: np.ndarray
    x3_hat: np.ndarray
    z1: np.ndarray
    z2: np.ndarray
    x1_d: np.ndarray
    x1_d_dot: np.ndarray
    x1_d_ddot: np.ndarray
    je_inv: np.ndarray


class TrackingError(NamedTuple):
    """Everything a law's surface may need at one tick; build it with controller.surfaces.tracking_error.

    xi_tilde: (n,) [eta1 - eta1_d; eps_tilde; q - q_d] (2.9) (see surfaces.quaternion_error for the sign of
        eps_tilde), or the Euler form (2.12);
    zeta: (n,) velocity (estimated), base body frame (2.3);
    zeta_d: (n,) desired velocity (2.4) expressed in the actual base body frame, or None (zeros);
    eta_tilde: scalar part of p_tilde (2.8);
    rotation: (3, 3) R_B^I(p) of the base (body -> inertial), or None (identity);
    zeta_r, zeta_r_dot: (n,) SRMTP reference velocity (7.6) and its derivative (None: differentiated);
    x: (7 + n - 6,) configuration [eta1, p, q] for the model terms, or None;
    hosmo: HosmoTerms for the "hosmo" surface, or None;
    quaternion_d: (4,) desired base quaternion p_d [x, y, z, w], or None (the PID's Euler error (2.12)).
    """

    xi_tilde: np.ndarray
    zeta: np.ndarray
    zeta_d: np.ndarray | None = None
    eta_tilde: float = 1.0
    rotation: np.ndarray | None = None
    zeta_r: np.ndarray | None = None
    zeta_r_dot: np.ndarray | None = None
    x: np.ndarray | None = None
    hosmo: HosmoTerms | None = None
    quaternion_d: np.ndarray | None = None


class LawOutput(NamedTuple):
    """tau (n,) generalized force; sigma (n,) sliding variable (or the error the law acts on);
    k1, k2 (n,) adaptive gains (alpha, beta for the STA; k1, k2 for the adaptive GSTA), empty otherwise."""

    tau: np.ndarray
    sigma: np.ndarray
    k1: np.ndarray = _EMPTY
    k2: np.ndarray = _EMPTY


class NominalModel(Protocol):
    """The nominal model a model-based law uses: M(x) zeta_dot + h(x, zeta) = tau (2.1)."""

    def mass_matrix(self, x: np.ndarray) -> np.ndarray: ...  # (n, n), added mass included

    def bias(self, x: np.ndarray, zeta: np.ndarray) -> np.ndarray: ...  # h = C zeta + D zeta + g

    def restoring(self, x: np.ndarray) -> np.ndarray: ...  # g(q, R) alone


class VehicleModel:
    """`NominalModel` over the vehicle package (vehicle.mass_matrix / vehicle.bias, still water)."""

    def __init__(self, model: Any, data: Any):
        import vehicle  # late: the controller may run its non-model laws without Pinocchio loaded

        self._vehicle, self.model, self.data = vehicle, model, data
        self._zero = None
        self._m_key: bytes | None = None
        self._m: np.ndarray | None = None

    def mass_matrix(self, x: np.ndarray) -> np.ndarray:
        """M(x); the last one is kept, so a law and the HOSMO's input term in the same tick share one pass
        (the returned array is read-only)."""
        key = np.asarray(x, dtype=float).tobytes()
        if key != self._m_key:
            M = np.array(self._vehicle.mass_matrix(self.model, self.data, x), dtype=float)
            M.flags.writeable = False
            self._m, self._m_key = M, key
        return self._m

    def bias(self, x: np.ndarray, zeta: np.ndarray) -> np.ndarray:
        return np.asarray(self._vehicle.bias(self.model, self.data, x, zeta, (0.0, 0.0, 0.0)))

    def restoring(self, x: np.ndarray) -> np.ndarray:
        if self._zero is None:
            self._zero = np.zeros(len(np.asarray(x)) - 1)
        return self.bias(x, self._zero)


def as_model(model: Any) -> NominalModel | None:
    """None, a NominalModel, or a (vehicle.Model, vehicle.Data) pair -> NominalModel | None."""
    if model is None:
        return None
    if isinstance(model, tuple) and len(model) == 2:
        return VehicleModel(*model)
    for name in ("mass_matrix", "bias", "restoring"):
        if not callable(getattr(model, name, None)):
            raise ValueError(f"model: expected (vehicle.Model, vehicle.Data) or an object with {name}()")
    return model


def gain_vector(name: str, value: Any, n: int, positive: bool = True, allow_zero: bool = False) -> np.ndarray:
    """A params field (scalar or length-n sequence) -> read-only (n,) float array, checked."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected a scalar or {n} values, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: must be finite, got {arr.tolist()}")
    if positive and (np.any(arr < 0.0) or (not allow_zero and np.any(arr == 0.0))):
        raise ValueError(f"{name}: must be {'>= 0' if allow_zero else '> 0'}, got {arr.tolist()}")
    arr.flags.writeable = False
    return arr


def upper_bound(name: str, value, start_name: str, start: np.ndarray, n: int) -> np.ndarray:
    """An adaptive gain's opt-in bound (k1_max, alpha_max): (n,) read-only, each > 0 and >= the start."""
    bound = gain_vector(name, value, n)
    if np.any(bound < start):
        bad = np.flatnonzero(bound < start).tolist()
        raise ValueError(
            f"{name}: must be >= {start_name} for every coordinate, below it at {bad}: "
            f"{bound[bad].tolist()} < {start[bad].tolist()}"
        )
    return bound


def check_vector(name: str, value: Any, n: int) -> np.ndarray:
    """An input vector of length n, finite, as float array (raises ValueError naming `name`)."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected shape ({n},), got {arr.shape}")
    if not is_finite(arr):
        raise ValueError(f"{name}: contains NaN or inf")
    return arr


def check_dt(dt: float) -> float:
    dt = float(dt)
    if not (dt > 0.0 and np.isfinite(dt)):
        raise ValueError(f"dt: must be a finite positive time step, got {dt!r}")
    return dt


def make(name: str, preset_or_params: Any, n: int = 14, model: Any = None):
    """Build law `name` (one of NAMES); same as controller.laws.make."""
    from controller import laws

    return laws.make(name, preset_or_params, n=n, model=model)


def params_from(cls: type, preset_or_params: Any, law: str) -> Any:
    """Resolve the params argument of `make` into an instance of `cls` (dataclass of that law)."""
    if isinstance(preset_or_params, cls):
        return preset_or_params
    if isinstance(preset_or_params, str):
        from controller import presets

        preset_or_params = presets.get(preset_or_params)
    params = getattr(preset_or_params, "params", None)
    if params is not None and getattr(preset_or_params, "law", None) is not None:
        if preset_or_params.law != law:
            raise ValueError(
                f"preset {preset_or_params.name!r} is for law {preset_or_params.law!r}, not {law!r}"
            )
        return params_from(cls, params, law)
    if isinstance(preset_or_params, Mapping):
        from bus.config import from_mapping

        return from_mapping(cls, preset_or_params, prefix="controller.law")
    if dataclasses.is_dataclass(preset_or_params):
        raise ValueError(f"law {law!r} takes {cls.__name__}, got {type(preset_or_params).__name__}")
    raise ValueError(f"law {law!r}: cannot build parameters from {preset_or_params!r}")


class Law:
    """Common part of every law: parameters, surface, model, and the numerical d/dt zeta_r.

    Subclasses set `name`, `params_type`, `surfaces_allowed`, `needs_model`, and implement `_reset` and
    `_update(dt, err, sigma, zeta_r) -> LawOutput`.
    """

    name = ""
    params_type: type = object
    surfaces_allowed: tuple[str, ...] = SURFACES
    needs_model = False

    def __init__(self, params: Any, n: int = 14, model: Any = None):
        from controller import surfaces

        self._surfaces = surfaces
        if not isinstance(params, self.params_type):
            raise ValueError(
                f"{self.name}: expected {self.params_type.__name__}, got {type(params).__name__}"
            )
        if not isinstance(n, int) or n < 1:
            raise ValueError(f"n: expected a positive integer, got {n!r}")
        self.params, self.n = params, n
        self.surface = getattr(params, "surface", "srmtp")
        if self.surface not in self.surfaces_allowed:
            raise ValueError(
                f"{self.name}.surface: {self.surface!r} not one of {list(self.surfaces_allowed)}"
            )
        if self.surface in ("quaternion", "hosmo", "virtual", "none") and n < 6:
            raise ValueError(f"surface {self.surface!r} needs n >= 6 (3 position, 3 orientation), got {n}")
        if self.surface == "virtual":
            self.kp = gain_vector("surface_kp", params.surface_kp, 3)
            self.kq = gain_vector("surface_kq", params.surface_kq, n - 6)
            self.ko = gain_vector("surface_ko", getattr(params, "surface_ko", 1.0), 3)
        else:
            self.kp = self.kq = self.ko = None
        self.model = as_model(model)
        if self.model is None and (self.needs_model or self.surface == "hosmo"):
            raise ValueError(f"{self.name} with surface {self.surface!r} needs the nominal model (model=...)")
        self._zr_prev: np.ndarray | None = None
        self.reset()

    def reset(self) -> None:
        """Back to the initial state (integrators, adaptive gains, zeta_r history)."""
        self._zr_prev = None
        self._reset()

    def _reset(self) -> None:
        pass

    def update(self, t: float, dt: float, err: TrackingError) -> LawOutput:
        """One control tick: err at time t, dt since the previous tick -> LawOutput."""
        dt = check_dt(dt)
        n = self.n
        if not isinstance(err, TrackingError):
            raise ValueError(f"err: expected TrackingError, got {type(err).__name__}")
        if err.xi_tilde.shape != (n,) or err.zeta.shape != (n,):
            raise ValueError(
                f"err: xi_tilde {err.xi_tilde.shape} and zeta {err.zeta.shape} must both be ({n},)"
            )
        if self.surface == "none":
            sigma, zeta_r = err.xi_tilde, None
        else:
            sigma, zeta_r = self._surfaces.surface(self.surface, err, self.kp, self.kq, self.ko)
        if sigma.shape != (n,) or not is_finite(sigma):
            raise ValueError(f"err: the {self.surface} surface is not finite (NaN or inf in the inputs)")
        out = self._update(dt, err, sigma, zeta_r)
        if not is_finite(out.tau):
            raise ValueError(f"{self.name}: tau is not finite (check the model and err.x)")
        return out

    def _update(self, dt: float, err: TrackingError, sigma: np.ndarray, zeta_r) -> LawOutput:
        raise NotImplementedError

    # helpers for subclasses ----------------------------------------------------------------------------

    def zeta_r_dot(self, dt: float, err: TrackingError, zeta_r: np.ndarray) -> np.ndarray:
        """err.zeta_r_dot if given, else the backward difference of zeta_r (zero on the first tick)."""
        if err.zeta_r_dot is not None and self.surface == "srmtp":
            out = check_vector("err.zeta_r_dot", err.zeta_r_dot, self.n)
        elif self._zr_prev is None:
            out = np.zeros(self.n)
        else:
            out = (zeta_r - self._zr_prev) / dt
        self._zr_prev = zeta_r.copy()
        return out

    def state_x(self, err: TrackingError) -> np.ndarray:
        if err.x is None:
            raise ValueError(f"err.x: {self.name} needs the configuration for its model terms")
        return err.x

    def sliding_input(self, err: TrackingError, u: np.ndarray) -> np.ndarray:
        """tau from the sliding-mode input u of the STA/GSTA family: (3.17)/(4.37) on the HOSMO surface,
        tau = T^-1 u (4.11) on the quaternion surface when `input_transform` is set, u itself otherwise."""
        if self.surface == "hosmo":
            return self.hosmo_input(err, u)
        if self.surface == "quaternion" and self.params.input_transform:
            return self._surfaces.t_inverse_apply(err, u)
        return u

    def hosmo_input(self, err: TrackingError, u: np.ndarray) -> np.ndarray:
        """(3.17)/(4.37): tau = M J_e^-1 (-x2_hat - z1 + x1_d_dot - x3_hat - z2 + x1_d_ddot + u).

        The thesis prints J_e^-1 M (...); with x2 = J_e zeta, x2_dot = J_e M^-1 (tau - h) + J_e_dot zeta, so
        the input that makes d/dt sigma_e_hat = u is M J_e^-1 (...) (J_e and M do not commute)."""
        h = err.hosmo
        a = -h.x2_hat - h.z1 + h.x1_d_dot - h.x3_hat - h.z2 + h.x1_d_ddot + u
        return self.model.mass_matrix(self.state_x(err)) @ (h.je_inv @ a)
