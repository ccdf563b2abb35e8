"""Scenario files: load a TOML scenario, validate every key before anything starts, resolve it.

A scenario (``ops/scenarios/*.toml``) has these top-level sections, each validated by its owner:

=============  ==========================================  =================================================
section        what                                        validated by
=============  ==========================================  =================================================
[scenario]     name, description, duration_s, seed, mode  `ScenarioSection` (here)
[vehicle]      model, base_link, plant_model               `VehicleSection` (here)
[rates]        controller (tick), sensors, truth, mocap    `Rates` (here)
[faults]       ``[[faults.events]]`` kill/pause/...        `Faults` (here)
[bus]          Zenoh endpoints                             ``bus.session.BusConfig``
[plant]        profile + overrides                         ``plant_emulator.config.PlantConfig``
[mocap]        measurement model                           ``mocap_bridge.config.MocapConfig``
[controller]   law, preset, observer, ...                  ``controller.config.ControllerConfig``
[driver]       force map, limits, watchdog                 ``thruster_driver.config.DriverConfig``
[reference]    set-point schedule (degrees in *_deg keys)  ``controller.references.Schedule``
=============  ==========================================  =================================================

Every error is a `bus.config.ConfigError` whose key is the dotted path (``mocap.latncy_s``), so a misspelt
key, a wrong unit (units are in key names: ``duration_min`` is unknown, ``duration_s`` is not) or an
impossible value is named before a single process starts.

The *resolved* scenario (``Scenario.resolved()``, written to the run directory as JSON and handed to every
process as ``--scenario RESOLVED.json``) is the file's mapping with the command-line overrides applied and the
sections owned here filled with their defaults; each process re-reads its own section with its own
``from_mapping``. The ``[rates]`` section is the authority for rates: where a delegated section declares a
``rate_hz`` field and the file leaves it out, the resolved scenario carries the ``[rates]`` value, and a file
value that disagrees with ``[rates]`` is refused.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bus.config import ConfigError, from_mapping, to_mapping
from ops.scenario_sections import (  # noqa: F401 - re-exported
    FAULT_KINDS,
    MODES,
    NODES,
    PROCESS_FAULTS,
    TRANSPORTS,
    VEHICLE_MODELS,
    Fault,
    Faults,
    Rates,
    ScenarioSection,
    VehicleSection,
)

SCENARIO_DIR = Path(__file__).with_name("scenarios")
DEFAULT_SCENARIO = "inspection_2020_short"

OWN_SECTIONS: dict[str, type] = {
    "scenario": ScenarioSection,
    "vehicle": VehicleSection,
    "rates": Rates,
    "faults": Faults,
}
DELEGATED_SECTIONS: dict[str, tuple[str, str]] = {
    "bus": ("bus.session", "BusConfig"),
    "plant": ("plant_emulator.config", "PlantConfig"),
    "mocap": ("mocap_bridge.config", "MocapConfig"),
    "controller": ("controller.config", "ControllerConfig"),
    "driver": ("thruster_driver.config", "DriverConfig"),
    "reference": ("controller.references", "Schedule"),
}
SECTION_ORDER = (
    "scenario",
    "vehicle",
    "rates",
    "bus",
    "plant",
    "mocap",
    "controller",
    "driver",
    "reference",
    "faults",
)
RATE_OF_SECTION = {"mocap": "mocap_hz", "controller": "controller_hz", "driver": "controller_hz"}
"""A delegated section's ``rate_hz`` field is filled from (and must agree with) this ``[rates]`` field."""

CLI_OVERRIDES = {
    "controller": "controller.law",
    "preset": "controller.preset",
    "observer": "controller.observer",
    "profile": "plant.profile",
    "mode": "scenario.mode",
    "duration": "scenario.duration_s",
    "seed": "scenario.seed",
    "transport": "scenario.transport",
}
"""`ops run` option -> the dotted scenario key it overrides."""


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: the raw mapping (overrides applied) and one validated object per section."""

    path: Path | None
    raw: Mapping[str, Any]
    scenario: ScenarioSection
    vehicle: VehicleSection
    rates: Rates
    faults: Faults
    configs: Mapping[str, Any]
    """Delegated section -> the owner's validated config object (or None when the owner's package is not
    importable here: see `unchecked`)."""
    unchecked: Mapping[str, str]
    """Delegated section -> why it could not be validated (owner package missing). Empty when complete."""
    notes: tuple[str, ...] = ()
    """What loading changed beyond the overrides asked for (e.g. gains a law override could not carry)."""

    @property
    def name(self) -> str:
        return self.scenario.name

    def resolved(self) -> dict[str, Any]:
        """The JSON-ready resolved scenario every process is started with (see module docstring)."""
        out: dict[str, Any] = {}
        for section in SECTION_ORDER:
            if section in OWN_SECTIONS:
                out[section] = to_mapping(getattr(self, section))
            elif section in self.raw:
                out[section] = copy.deepcopy(dict(self.raw[section]))
                rate_field = RATE_OF_SECTION.get(section)
                cfg = self.configs.get(section)
                if rate_field and cfg is not None and _has_field(cfg, "rate_hz"):
                    out[section].setdefault("rate_hz", getattr(self.rates, rate_field))
        return out

    def full(self) -> dict[str, Any]:
        """Every section with every default filled in (for the record; not re-read by the processes)."""
        out = self.resolved()
        for section, cfg in self.configs.items():
            if cfg is not None and dataclasses.is_dataclass(cfg):
                out[section] = to_mapping(cfg)
        return out

    def write(self, directory: Path) -> Path:
        """Write ``scenario.json`` (resolved) and ``scenario.full.json`` into `directory`; return the 1st."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        path = directory / "scenario.json"
        path.write_text(json.dumps(self.resolved(), indent=2, default=_json_default) + "\n")
        (directory / "scenario.full.json").write_text(
            json.dumps(self.full(), indent=2, default=_json_default) + "\n"
        )
        return path

    def summary(self) -> str:
        """A few lines for `ops check` and the run header."""
        s, v, r = self.scenario, self.vehicle, self.rates
        plant = v.plant if v.plant == v.model else f"{v.plant} (controller believes {v.model})"
        ctrl = self.raw.get("controller", {})
        plant_profile = self.raw.get("plant", {}).get("profile", "?")
        lines = [
            f"{s.name}: {s.description}",
            f"  vehicle     {plant}, base link {v.base_link}",
            f"  run         {s.mode}, {s.duration_s:g} s, seed {s.seed}"
            + (f", transport {s.transport}" if s.transport != "zenoh" else "")
            + (f", command delay {s.command_delay_ticks} tick(s)" if s.command_delay_ticks else ""),
            f"  rates       tick {r.controller_hz:g} Hz, sensors {r.sensors_hz:g} Hz, "
            f"truth {r.truth_hz:g} Hz, "
            f"mocap {r.mocap_hz:g} Hz",
            f"  controller  law {_attr(self, 'controller', 'law', ctrl.get('law', '?'))}, "
            f"preset {_attr(self, 'controller', 'preset', ctrl.get('preset', '?'))}, "
            f"observer {_attr(self, 'controller', 'observer', ctrl.get('observer', '?'))}",
            f"  plant       profile {_attr(self, 'plant', 'profile', plant_profile)}",
            f"  faults      {len(self.faults.events)}"
            + "".join(f"; {f.kind} {f.node or f.index} at {f.at_s:g} s" for f in self.faults.events),
        ]
        if s.thesis:
            lines.append(f"  thesis      {s.thesis}")
        for section, why in self.unchecked.items():
            lines.append(f"  UNCHECKED   [{section}]: {why}")
        for note in self.notes:
            lines.append(f"  note        {note}")
        return "\n".join(lines)


def _attr(sc: Scenario, section: str, name: str, default: Any) -> Any:
    value = getattr(sc.configs.get(section), name, default)
    return default if callable(value) else value


def _has_field(obj: Any, name: str) -> bool:
    return dataclasses.is_dataclass(obj) and any(f.name == name for f in dataclasses.fields(obj))


def _json_default(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj):
        return to_mapping(obj)
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, (set, frozenset)):
        return sorted(obj)
    raise TypeError(f"cannot write {type(obj).__name__} to the resolved scenario")


def _check_finite(value: Any, key: str) -> None:
    """NaN/inf anywhere (TOML allows ``nan`` and ``inf``) is refused, in every section, owner or not."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(key, f"must be finite, got {value!r}")
    if isinstance(value, Mapping):
        for k, v in value.items():
            _check_finite(v, f"{key}.{k}" if key else str(k))
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_finite(v, f"{key}[{i}]")


def _owner_class(section: str) -> tuple[type | None, str]:
    module_name, class_name = DELEGATED_SECTIONS[section]
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        return None, f"{module_name} is not importable ({exc})"
    cls = getattr(module, class_name, None)
    if cls is None:
        return None, f"{module_name} has no {class_name}"
    return cls, ""


def _prefixed(section: str, exc: Exception) -> ConfigError:
    """Re-raise an owner's error with the key made dotted from the section (owners may or may not prefix)."""
    if isinstance(exc, ConfigError):
        key = exc.key or ""
        message = str(exc)
        if key and message.startswith(f"{key}: "):
            message = message[len(key) + 2 :]
        if key == section or key.startswith(section + ".") or key.startswith(section + "["):
            return ConfigError(key, message)
        return ConfigError(f"{section}.{key}" if key else section, message)
    return ConfigError(section, f"{type(exc).__name__}: {exc}")


def validate_delegated(section: str, data: Mapping[str, Any]) -> tuple[Any, str]:
    """Validate one delegated section with its owner's ``from_mapping``; (config, "") or (None, why)."""
    cls, why = _owner_class(section)
    if cls is None:
        return None, why
    try:
        if hasattr(cls, "from_mapping"):
            return cls.from_mapping(data), ""
        if hasattr(cls, "from_dict"):
            return cls.from_dict(data), ""
        return from_mapping(cls, data, section), ""
    except (ConfigError, ValueError, TypeError, KeyError) as exc:
        raise _prefixed(section, exc) from exc


def apply_overrides(raw: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of `raw` with ``{"section.key": value}`` set (sections created as needed)."""
    out = copy.deepcopy(dict(raw))
    for dotted, value in overrides.items():
        if value is None:
            continue
        parts = str(dotted).split(".")
        if len(parts) < 2 or not all(parts):
            raise ConfigError(str(dotted), "an override must be 'section.key'")
        node = out
        for p in parts[:-1]:
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise ConfigError(".".join(parts[: parts.index(p) + 1]), "is not a table")
            node = nxt
        node[parts[-1]] = value
    return out


def validate(raw: Mapping[str, Any], path: Path | None = None) -> Scenario:
    """Validate a scenario mapping (top-level keys, own sections, each delegated section, cross checks)."""
    if not isinstance(raw, Mapping):
        raise ConfigError("", f"a scenario must be a table, got {type(raw).__name__}")
    raw = _canonical_law(raw)
    known = set(OWN_SECTIONS) | set(DELEGATED_SECTIONS)
    for key, value in raw.items():
        if key not in known:
            import difflib

            close = difflib.get_close_matches(str(key), sorted(known), n=1)
            hint = f" (did you mean '[{close[0]}]'?)" if close else f" (sections: {', '.join(SECTION_ORDER)})"
            raise ConfigError(str(key), "unknown section" + hint)
        if not isinstance(value, Mapping):
            raise ConfigError(str(key), f"expected a table [{key}], got {value!r}")
    _check_finite(raw, "")
    if "scenario" not in raw:
        raise ConfigError("scenario", "missing section [scenario] (at least its name)")
    own = {name: from_mapping(cls, raw.get(name, {}), name) for name, cls in OWN_SECTIONS.items()}
    rates: Rates = own["rates"]
    configs: dict[str, Any] = {}
    unchecked: dict[str, str] = {}
    for section in DELEGATED_SECTIONS:
        data: Mapping[str, Any] = raw.get(section, {})
        cfg, why = validate_delegated(section, data)
        configs[section] = cfg
        if why:
            unchecked[section] = why
            continue
        rate_field = RATE_OF_SECTION.get(section)
        if rate_field and "rate_hz" in data and _has_field(cfg, "rate_hz"):
            if not math.isclose(float(data["rate_hz"]), getattr(rates, rate_field), rel_tol=1e-9):
                raise ConfigError(
                    f"{section}.rate_hz",
                    f"{data['rate_hz']!r} disagrees with rates.{rate_field} = {getattr(rates, rate_field):g} "
                    f"(set the rate once, in [rates])",
                )
    _check_preset(raw.get("controller", {}), own["vehicle"], configs.get("controller"))
    scenario: ScenarioSection = own["scenario"]
    for i, fault in enumerate(own["faults"].events):
        key = f"faults.events[{i}]"
        if fault.at_s >= scenario.duration_s:
            raise ConfigError(
                f"{key}.at_s",
                f"{fault.at_s:g} s is not before the end of the run "
                f"(scenario.duration_s = {scenario.duration_s:g} s)",
            )
        if fault.kind in PROCESS_FAULTS and not fault.node:
            raise ConfigError(f"{key}.node", f"a '{fault.kind}' fault must name the node")
        if fault.kind == "joint_torque_limited" and fault.value < 0:
            raise ConfigError(f"{key}.value", "a torque limit is >= 0 Nm")
        if fault.kind == "mocap_outliers" and fault.value <= 0:
            raise ConfigError(f"{key}.value", "an outlier burst needs its displacement value > 0 m")
        if fault.kind == "pause" and fault.duration_s <= 0:
            raise ConfigError(f"{key}.duration_s", "a 'pause' fault needs duration_s > 0")
        if fault.restart and (fault.kind != "kill" or fault.on_failure != "continue"):
            raise ConfigError(
                f"{key}.restart",
                "restart = true goes with kind = 'kill' and on_failure = "
                "'continue' (the run must go on for the node to rejoin it)",
            )
        if fault.restart and scenario.mode != "realtime":
            raise ConfigError(
                f"{key}.restart",
                "a restarted node rejoins a real-time run only (in lockstep "
                "the chain would wait for the ticks it lost)",
            )
        if (
            fault.kind
            in (
                "thruster_failure",
                "joint_failure",
                "thruster_stuck",
                "thruster_reversed",
                "joint_torque_limited",
            )
            and fault.index < 0
        ):
            raise ConfigError(f"{key}.index", f"a '{fault.kind}' fault needs the actuator index (0-based)")
    return Scenario(
        path=path,
        raw=copy.deepcopy(dict(raw)),
        scenario=scenario,
        vehicle=own["vehicle"],
        rates=rates,
        faults=own["faults"],
        configs=configs,
        unchecked=unchecked,
    )


def _canonical_law(raw: Mapping[str, Any]) -> Mapping[str, Any]:
    """`raw` with ``controller.law`` spelled as the controller names it (the thesis's abbreviations, any case,
    are accepted: controller.config.canonical_law)."""
    ctrl = raw.get("controller")
    if not isinstance(ctrl, Mapping) or "law" not in ctrl:
        return raw
    try:
        from controller.config import canonical_law
    except ImportError:
        return raw
    law = canonical_law(ctrl["law"])
    return raw if law == ctrl["law"] else {**raw, "controller": {**ctrl, "law": law}}


def _presets():
    try:
        from controller import presets
    except ImportError:
        return None
    return presets


def _check_preset(section: Mapping[str, Any], vehicle: VehicleSection, cfg: Any) -> None:
    """``controller.preset`` must exist and be a preset of ``controller.law`` (the gains of one law are
    meaningless to another)."""
    presets = _presets()
    if presets is None or cfg is None or not getattr(cfg, "preset", ""):
        return
    try:
        preset = presets.get(cfg.preset)
    except ValueError as exc:
        raise ConfigError("controller.preset", str(exc).removeprefix("preset: ")) from None
    if preset.law != cfg.law:
        names = [p.name for p in presets.for_law(cfg.law) if p.vehicle == vehicle.model]
        raise ConfigError(
            "controller.preset",
            f"{cfg.preset!r} is a {preset.law} preset, not {cfg.law} "
            f"(presets of {cfg.law} for {vehicle.model}: {', '.join(names)})",
        )


def preset_for(law: str, model: str, like: str = "") -> str:
    """The preset of `law` for vehicle `model` closest to preset `like` (same table chapter, same case
    suffix), e.g. ("pid", "eelume_2020", "table_6_1") -> "table_6_4"; "" when the law has none."""
    presets = _presets()
    if presets is None:
        return ""
    cands = [p.name for p in presets.for_law(law) if p.vehicle == model] or [
        p.name for p in presets.for_law(law)
    ]
    if not cands:
        return ""

    def score(name: str) -> tuple[int, int]:
        chapter = like.split("_")[1:2] == name.split("_")[1:2]
        case = like.split("_", 3)[3:] == name.split("_", 3)[3:]
        return (chapter, case)

    return max(cands, key=lambda n: (score(n), -cands.index(n)))


def find(name_or_path: str | Path | None = None) -> Path:
    """The scenario file for a name (``c_shape_2016``), a file name or a path; default `DEFAULT_SCENARIO`."""
    if name_or_path is None or str(name_or_path) == "":
        name_or_path = DEFAULT_SCENARIO
    p = Path(name_or_path)
    if p.suffix in (".toml", ".json") and p.exists():
        return p
    candidate = SCENARIO_DIR / (p.name if p.suffix == ".toml" else f"{p.name}.toml")
    if candidate.exists():
        return candidate
    names = ", ".join(sorted(f.stem for f in SCENARIO_DIR.glob("*.toml")))
    raise ConfigError("scenario", f"no scenario {str(name_or_path)!r} (a file, or one of: {names})")


def read(path: str | Path) -> dict[str, Any]:
    """Parse a scenario file (TOML, or the resolved JSON of a previous run)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError("scenario", f"cannot read {path}: {exc}") from exc
    try:
        return json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError("scenario", f"{path}: not valid {path.suffix[1:].upper()}: {exc}") from exc


def load(name_or_path: str | Path | None = None, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Find, parse, override (``{"section.key": value}``) and validate a scenario. Overriding the law alone
    picks that law's preset closest to the file's (`preset_for`)."""
    path = find(name_or_path)
    overrides = dict(overrides or {})
    raw = read(path)
    if "controller.law" in overrides:
        overrides["controller.law"] = _canonical_law({"controller": {"law": overrides["controller.law"]}})[
            "controller"
        ]["law"]
    notes: list[str] = []
    if "controller.law" in overrides and "controller.preset" not in overrides:
        model = str(overrides.get("vehicle.model", raw.get("vehicle", {}).get("model", "eelume_2020")))
        like = str(raw.get("controller", {}).get("preset", ""))
        overrides["controller.preset"] = preset_for(str(overrides["controller.law"]), model, like)
        if "controller.gains" not in overrides:
            raw, notes = _carry_gains(raw, str(overrides["controller.law"]))
    raw = apply_overrides(raw, overrides)
    return dataclasses.replace(validate(raw, path), notes=tuple(notes))


def _carry_gains(raw: Mapping[str, Any], law: str) -> tuple[dict[str, Any], list[str]]:
    """A law override keeps the file's ``controller.gains`` that are gains of the new law and drops the
    others, each dropped one named in a note (the file's gains belong to its own law: a k1_max of the
    adaptive GSTA means nothing to STA-adaptive). An unknown law is left for validation to name."""
    gains = raw.get("controller", {}).get("gains")
    if not isinstance(gains, Mapping) or not gains:
        return dict(raw), []
    try:
        from controller import laws

        names = {f.name for f in dataclasses.fields(laws.params_type(law))}
    except Exception:  # noqa: BLE001 - no controller package here, or an unknown law: validation says so
        return dict(raw), []
    out = copy.deepcopy(dict(raw))
    kept = {k: v for k, v in gains.items() if k in names}
    out["controller"]["gains"] = kept
    dropped = sorted(set(gains) - set(kept))
    return out, [f"controller.gains.{k} dropped: not a gain of {law}" for k in dropped]


PROCESS_PACKAGES = ("plant_emulator", "mocap_bridge", "controller", "thruster_driver")


def check_processes(sc: Scenario) -> None:
    """Build every rig process's node from the resolved scenario exactly as the process does at start
    (``<package>.node.build``, no bus), so what would stop a process a few seconds into `ops run` (a gain
    the law does not have, a fault that cannot act, ...) is a ConfigError now, naming the key."""
    resolved = json.loads(json.dumps(sc.resolved(), default=_json_default))  # what the processes read
    for package in PROCESS_PACKAGES:
        try:
            module = importlib.import_module(f"{package}.node")
        except ImportError as exc:
            raise ConfigError(package, f"cannot be imported: {exc}") from None
        try:
            module.build(resolved)
        except ConfigError:
            raise
        except (ValueError, TypeError, KeyError) as exc:
            text = str(exc)
            key, sep, rest = text.partition(": ")
            if sep and " " not in key and "." in key:
                raise ConfigError(key, rest) from None
            raise ConfigError(package, f"{type(exc).__name__}: {text}") from None


def list_scenarios(directory: Path = SCENARIO_DIR) -> list[tuple[str, str, str]]:
    """(name, mode/duration/vehicle, description) of every scenario file, sorted by name; broken files are
    listed with their error instead."""
    rows = []
    for f in sorted(Path(directory).glob("*.toml")):
        try:
            raw = read(f)
            s = from_mapping(ScenarioSection, raw.get("scenario", {}), "scenario")
            v = from_mapping(VehicleSection, raw.get("vehicle", {}), "vehicle")
            law = raw.get("controller", {}).get("law", "?")
            rows.append((f.stem, f"{v.plant:<17} {law:<13} {s.duration_s:>6g} s", s.description))
        except ConfigError as exc:
            rows.append((f.stem, "INVALID", str(exc)))
    return rows
