"""PlantConfig: the plant's switches, water, integrator, actuator parameters and two profiles.

- `ideal` (the thesis's simulations): neutral buoyancy, centre of gravity at the centre of buoyancy,
  instantaneous linear thrusters, joints that apply exactly the (limited) torque they are given.
- `lab` (the MC-lab as we reconstruct it): 0.5 % heavy (the 2020 robot was observed slightly negatively
  buoyant, thesis Section 6.3), centre of gravity 1 cm below the centre of buoyancy, thrusters with a dead
  zone, weaker reverse, saturation and a 0.1 s lag, joints with a dead zone and a delay.

Every number is a field. The actuator fields (`thruster`, `joint`, `servo`) hold *overrides* of the profile's
actuator parameters (a mapping of field name to value, e.g. ``{"tau_s": 0.2}``): the vehicle-dependent numbers
(maximum thrust, joint torque limit) come from the vehicle description unless overridden there.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from bus.config import ConfigError, field, from_mapping, to_mapping
from vehicle import Description, Hydro

from .actuators import JointParams, ServoParams, ThrusterParams

PROFILES = ("ideal", "lab")
INTEGRATORS = ("rk4", "rk2", "euler")
_ACTUATORS = {"thruster": ThrusterParams, "joint": JointParams, "servo": ServoParams}
_LAB = {
    "buoyancy_factor": 0.995,
    "cg_offset_m": 0.01,
    "sensor_noise_orientation_deg": 0.05,
    "sensor_noise_joint_deg": 0.05,
}


@dataclass(frozen=True)
class PlantConfig:
    """The plant's configuration (scenario section ``[plant]``). Default = the `ideal` profile."""

    profile_name: str = field("ideal", choices=PROFILES, doc="the profile (key `profile` in a scenario)")
    added_mass: bool = field(True, doc="added mass inside M and its Kirchhoff terms")
    drag: bool = field(True, doc="linear and quadratic drag on the velocity relative to the water")
    restoring: bool = field(True, doc="weight at the centre of gravity, buoyancy at the centre of buoyancy")
    current_m_s: tuple[float, float, float] = field(
        (0.0, 0.0, 0.0), doc="water current, inertial frame [m/s]"
    )
    integrator: str = field("rk4", choices=INTEGRATORS, doc="fixed-step integrator")
    step_s: float = field(0.01, min=1e-5, max=0.01, doc="integrator step [s]; a plant step is cut to fit")
    buoyancy_factor: float = field(1.0, min=0.5, max=1.5, doc="buoyancy / weight of every link")
    cg_offset_m: float = field(0.0, min=-0.05, max=0.05, doc="centre of gravity below centre of buoyancy [m]")
    c_a: float = field(1.0, min=0.0, doc="Table 2.1 added mass coefficient")
    c_dx: float = field(0.2, min=0.0, doc="Table 2.1 non-linear surge drag")
    c_dphi: float = field(0.1, min=0.0, doc="Table 2.1 non-linear roll drag")
    c_dc: float = field(0.5, min=0.0, doc="Table 2.1 cross-flow drag")
    c_dl: float = field(0.1, min=0.0, doc="Table 2.1 linear drag")
    alpha: float = field(0.2, min=0.0, doc="Table 2.1 surge added mass ratio")
    beta: float = field(0.1, min=0.0, doc="Table 2.1 surge linear drag ratio")
    gamma: float = field(0.1, min=0.0, doc="Table 2.1 roll linear drag ratio")
    rho_kg_m3: float = field(1000.0, min=1.0, doc="water density")
    g_m_s2: float = field(9.81, min=0.0, doc="gravity")
    sensor_noise_orientation_deg: float = field(
        0.0, min=0.0, doc="robot orientation noise (plant node) [deg]"
    )
    sensor_noise_joint_deg: float = field(0.0, min=0.0, doc="robot joint angle noise (plant node) [deg]")
    command_timeout_s: float = field(
        0.5,
        min=0.0,
        doc="real time: no driver command received for this long [s, wall] -> zero thrust and "
        "joint torque, as the ESCs' own timeout (0 = off; lockstep waits for every command instead)",
    )
    thruster: dict[str, Any] = field({}, doc="overrides of ThrusterParams (e.g. tau_s)")
    joint: dict[str, Any] = field({}, doc="overrides of JointParams (2020 torque joints)")
    servo: dict[str, Any] = field({}, doc="overrides of ServoParams (2016 position joints)")

    def __post_init__(self):
        for name, cls in _ACTUATORS.items():
            value = getattr(self, name)
            if dataclasses.is_dataclass(value) and isinstance(value, cls):
                value = {f.name: getattr(value, f.name) for f in dataclasses.fields(cls)}
            if not isinstance(value, Mapping):
                raise ConfigError(
                    f"plant.{name}", f"expected a table of {cls.__name__} fields, got {value!r}"
                )
            known = {f.name for f in dataclasses.fields(cls)}
            for key in value:
                if key not in known:
                    raise ConfigError(
                        f"plant.{name}.{key}", f"unknown key (valid keys: {', '.join(sorted(known))})"
                    )
            object.__setattr__(self, name, dict(value))
            try:  # validate the values now, not when the plant starts
                self._actuator(name, None)
            except (TypeError, ValueError) as exc:
                raise ConfigError(f"plant.{name}", str(exc)) from exc
        if len(self.current_m_s) != 3:
            raise ConfigError("plant.current_m_s", f"expected 3 values, got {self.current_m_s!r}")

    # ----------------------------------------------------------------------------------------------------
    @classmethod
    def profile(cls, name: str, **overrides) -> PlantConfig:
        """The `ideal` or `lab` profile, with any field overridden (ConfigError names a bad one)."""
        if name not in PROFILES:
            raise ConfigError("plant.profile", f"must be one of {list(PROFILES)}, got {name!r}")
        base = dict(_LAB) if name == "lab" else {}
        unknown = set(overrides) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ConfigError(f"plant.{sorted(unknown)[0]}", "unknown key")
        return cls(**{**base, **overrides, "profile_name": name})

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], prefix: str = "plant") -> PlantConfig:
        """From a scenario's ``[plant]`` table: ``profile = "ideal"|"lab"`` plus overrides of any field, by
        bus.config's rules (unknown keys, wrong types, NaN and out-of-range values raise ConfigError naming
        ``plant.<key>``)."""
        if not isinstance(mapping, Mapping):
            raise ConfigError(prefix, f"expected a table, got {mapping!r}")
        data = dict(mapping)
        name = data.pop("profile", data.get("profile_name", "ideal"))
        if name not in PROFILES:
            raise ConfigError(f"{prefix}.profile", f"must be one of {list(PROFILES)}, got {name!r}")
        base = to_mapping(cls.profile(name))
        return from_mapping(cls, {**base, **data, "profile_name": name}, prefix)

    def to_mapping(self) -> dict:
        """A scenario-ready table (``profile`` first), the inverse of `from_mapping`."""
        out = to_mapping(self)
        return {"profile": out.pop("profile_name"), **out}

    # ----------------------------------------------------------------------------------------------------
    def hydro(self) -> Hydro:
        """The vehicle.Hydro of this configuration (coefficients, switches, restoring offsets)."""
        names = {f.name for f in dataclasses.fields(Hydro)}
        return Hydro(**{k: getattr(self, k) for k in names})

    def _actuator(self, name: str, description: Description | None):
        cls = _ACTUATORS[name]
        vehicle_numbers: dict[str, float] = {}
        if description is not None and name == "thruster":
            vehicle_numbers = {"max_thrust_n": description.max_thrust_n}
        elif description is not None:
            vehicle_numbers = {"torque_limit_nm": description.joint_torque_limit_nm}
        params = {**vehicle_numbers, **getattr(self, name)}
        if self.profile_name == "lab":
            return cls.lab(**params)
        return cls.ideal_profile(**params) if cls is ThrusterParams else cls.ideal(**params)

    def thruster_params(self, description: Description) -> ThrusterParams:
        return self._actuator("thruster", description)

    def joint_params(self, description: Description) -> JointParams:
        return self._actuator("joint", description)

    def servo_params(self, description: Description) -> ServoParams:
        return self._actuator("servo", description)


PlantConfig.from_dict = PlantConfig.from_mapping  # the name ARCHITECTURE.md's configuration rule uses
