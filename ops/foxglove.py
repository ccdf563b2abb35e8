"""The robot in Foxglove's well-known schemas (JSON encoding), derived from ``plant/truth``: what the recorder
adds to a log so that Foxglove's 3D panel shows the robot with no plugin (docs/operating.md "Foxglove").

- ``/foxglove/transforms`` (``foxglove.FrameTransforms``), one per ``plant/truth`` message: a transform
  ``world`` -> ``link<i>`` (i = 1..n) per link, the logged link pose itself (translation = the link centre in
  the inertial frame [m], rotation = the link quaternion, body -> inertial, [x, y, z, w]).
- ``/foxglove/scene`` (``foxglove.SceneUpdate``), at most `scene_hz` per second of stamp time: one entity per
  link, in its own frame and frame-locked, holding the link's capsule (Foxglove has no capsule primitive: a
  cylinder along the link's x axis and a sphere at each end, the same shape as the Rerun monitor's capsule,
  length L and radius r of the vehicle description) and one arrow per thruster on that link (actual thrust,
  `arrow_m_per_n` metres per newton, from the thruster's point along its direction; reversed for reverse
  thrust). Entities have no lifetime (they stay until replaced by the next update).

Every message's ``timestamp`` is the truth message's ``header.stamp_ns``, as is its MCAP log time.
`SCHEMAS` holds the JSON Schemas the recorder declares for these channels, written from Foxglove's schema
reference (the fields used here are required; the primitive lists not used are plain arrays). Pure logic, no
Zenoh, no rerun.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import msgspec
import numpy as np

from bus import messages as bm
from ops.monitor_scene import Geometry

TRANSFORMS_TOPIC, SCENE_TOPIC = "/foxglove/transforms", "/foxglove/scene"
WORLD = "world"


def link_frame(i: int) -> str:
    """The frame name of link `i` (0-based index): ``link1`` .. ``link9`` (the thesis's numbering)."""
    return f"link{i + 1}"


# ---------------------------------------------------------------- JSON Schemas (Foxglove's well-known names)

_NUM = {"type": "number"}


def _obj(title: str, props: dict[str, Any], description: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {"title": title, "type": "object", "properties": props, "required": list(props)}
    if description:
        out["description"] = description
    return out


_TIME = _obj(
    "time",
    {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
)
_DURATION = _obj(
    "duration",
    {"sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
)
_VEC3 = _obj("foxglove.Vector3", {"x": _NUM, "y": _NUM, "z": _NUM})
_QUAT = _obj("foxglove.Quaternion", {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM})
_POSE = _obj("foxglove.Pose", {"position": _VEC3, "orientation": _QUAT})
_UNIT = {"type": "number", "minimum": 0, "maximum": 1}
_COLOR = _obj("foxglove.Color", {"r": _UNIT, "g": _UNIT, "b": _UNIT, "a": _UNIT})
_NONNEG = {"type": "number", "minimum": 0}
_ARROW = _obj(
    "foxglove.ArrowPrimitive",
    {
        "pose": _POSE,
        "shaft_length": _NONNEG,
        "shaft_diameter": _NONNEG,
        "head_length": _NONNEG,
        "head_diameter": _NONNEG,
        "color": _COLOR,
    },
)
_SPHERE = _obj("foxglove.SpherePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR})
_CYLINDER = _obj(
    "foxglove.CylinderPrimitive",
    {"pose": _POSE, "size": _VEC3, "bottom_scale": _UNIT, "top_scale": _UNIT, "color": _COLOR},
)
_KV = _obj("foxglove.KeyValuePair", {"key": {"type": "string"}, "value": {"type": "string"}})
_ENTITY = _obj(
    "foxglove.SceneEntity",
    {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "id": {"type": "string"},
        "lifetime": _DURATION,
        "frame_locked": {"type": "boolean"},
        "metadata": {"type": "array", "items": _KV},
        "arrows": {"type": "array", "items": _ARROW},
        "cubes": {"type": "array"},
        "spheres": {"type": "array", "items": _SPHERE},
        "cylinders": {"type": "array", "items": _CYLINDER},
        "lines": {"type": "array"},
        "triangles": {"type": "array"},
        "texts": {"type": "array"},
        "models": {"type": "array"},
    },
    "A visual element in a 3D scene",
)
_DELETION = _obj(
    "foxglove.SceneEntityDeletion", {"timestamp": _TIME, "type": {"enum": [0, 1]}, "id": {"type": "string"}}
)
_TRANSFORM = _obj(
    "foxglove.FrameTransform",
    {
        "timestamp": _TIME,
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": _VEC3,
        "rotation": _QUAT,
    },
)

SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.FrameTransforms": _obj(
        "foxglove.FrameTransforms",
        {"transforms": {"type": "array", "items": _TRANSFORM}},
        "An array of FrameTransform messages",
    ),
    "foxglove.SceneUpdate": _obj(
        "foxglove.SceneUpdate",
        {"deletions": {"type": "array", "items": _DELETION}, "entities": {"type": "array", "items": _ENTITY}},
        "An update to the entities displayed in a 3D scene",
    ),
}
TOPIC_SCHEMAS = {TRANSFORMS_TOPIC: "foxglove.FrameTransforms", SCENE_TOPIC: "foxglove.SceneUpdate"}


def schema_bytes(name: str) -> bytes:
    return msgspec.json.encode(SCHEMAS[name])


# ---------------------------------------------------------------- messages

_Y90 = (0.0, math.sqrt(0.5), 0.0, math.sqrt(0.5))  # cylinder axis z -> link axis x
_LINK_COLOR = {"r": 0.75, "g": 0.78, "b": 0.82, "a": 1.0}
_BASE_COLOR = {"r": 1.0, "g": 0.63, "b": 0.0, "a": 1.0}
_THRUST_COLOR = {"r": 0.9, "g": 0.15, "b": 0.1, "a": 1.0}
_ZERO_DURATION = {"sec": 0, "nsec": 0}


def stamp(ns: int) -> dict[str, int]:
    """Foxglove's time {sec, nsec} of `ns` nanoseconds (negative clamped to 0)."""
    sec, nsec = divmod(max(0, int(ns)), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _v(p) -> dict[str, float]:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _q(q) -> dict[str, float]:
    return {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])}


def x_to(direction) -> tuple[float, float, float, float]:
    """The unit quaternion [x, y, z, w] turning +x onto the unit vector `direction` (a Foxglove arrow points
    along its pose's +x)."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    if d[0] < -1.0 + 1e-12:
        return (0.0, 0.0, 1.0, 0.0)
    q = np.array([0.0, -d[2], d[1], 1.0 + d[0]])
    q /= np.linalg.norm(q)
    return tuple(float(c) for c in q)


class _Time(msgspec.Struct):
    sec: int
    nsec: int


class _Vector3(msgspec.Struct):
    x: float
    y: float
    z: float


class _Quaternion(msgspec.Struct):
    x: float
    y: float
    z: float
    w: float


class _FrameTransform(msgspec.Struct):
    timestamp: _Time
    parent_frame_id: str
    child_frame_id: str
    translation: _Vector3
    rotation: _Quaternion


class FrameTransforms(msgspec.Struct):
    """``foxglove.FrameTransforms`` (msgspec encodes it to the JSON the schema describes, fast: the recorder
    makes one per truth message)."""

    transforms: list[_FrameTransform]


_FRAMES = tuple(link_frame(i) for i in range(bm.N_LINKS))


def frame_transforms(truth: dict, stamp_ns: int) -> FrameTransforms:
    """``foxglove.FrameTransforms``: world -> link<i> for every link of a ``plant/truth`` message (a dict with
    ``link_position`` and ``link_quaternion``)."""
    ts = _Time(*divmod(max(0, int(stamp_ns)), 1_000_000_000))
    return FrameTransforms(
        [
            _FrameTransform(ts, WORLD, _FRAMES[i], _Vector3(*p), _Quaternion(*q))
            for i, (p, q) in enumerate(zip(truth["link_position"], truth["link_quaternion"], strict=True))
        ]
    )


@functools.lru_cache(maxsize=8)
def _static(g: Geometry) -> tuple[list[dict], list[tuple[int, dict, dict, dict]]]:
    """What does not move in a link's frame: per link its capsule primitives; per thruster (link, position,
    orientation for forward thrust, orientation for reverse thrust)."""
    capsules = []
    for i, (length, r) in enumerate(zip(g.lengths, g.radii, strict=True)):
        half = max(length / 2 - r, 0.0)
        color = _BASE_COLOR if i == g.base else _LINK_COLOR
        capsules.append(
            {
                "spheres": [
                    {
                        "pose": {"position": _v((s * half, 0.0, 0.0)), "orientation": _q((0, 0, 0, 1))},
                        "size": _v((2 * r, 2 * r, 2 * r)),
                        "color": color,
                    }
                    for s in (-1.0, 1.0)
                ],
                "cylinders": [
                    {
                        "pose": {"position": _v((0.0, 0.0, 0.0)), "orientation": _q(_Y90)},
                        "size": _v((2 * r, 2 * r, 2 * half)),
                        "bottom_scale": 1.0,
                        "top_scale": 1.0,
                        "color": color,
                    }
                ],
            }
        )
    thrusters = [
        (li, _v((x, 0.0, 0.0)), _q(x_to(d)), _q(x_to(np.negative(d))))
        for li, x, d in zip(g.thruster_link, g.thruster_x, g.thruster_dir, strict=True)
    ]
    return capsules, thrusters


def scene_update(truth: dict, stamp_ns: int, g: Geometry, arrow_m_per_n: float = 0.01) -> dict[str, Any]:
    """``foxglove.SceneUpdate``: per link its capsule and its thrusters' arrows, in the link's frame."""
    ts = stamp(stamp_ns)
    capsules, thrusters = _static(g)
    thrust = list(truth.get("thrust") or [])
    arrows: list[list[dict]] = [[] for _ in g.lengths]
    if len(thrust) == len(thrusters):
        for f, (li, position, forward, reverse) in zip(thrust, thrusters, strict=True):
            length = abs(float(f)) * arrow_m_per_n
            arrows[li].append(
                {
                    "pose": {"position": position, "orientation": forward if f >= 0 else reverse},
                    "shaft_length": 0.75 * length,
                    "shaft_diameter": 0.02,
                    "head_length": 0.25 * length,
                    "head_diameter": 0.04,
                    "color": _THRUST_COLOR,
                }
            )
    entities = [
        {
            "timestamp": ts,
            "frame_id": link_frame(i),
            "id": link_frame(i),
            "lifetime": _ZERO_DURATION,
            "frame_locked": True,
            "metadata": [],
            "arrows": arrows[i],
            "cubes": [],
            **capsules[i],
            "lines": [],
            "triangles": [],
            "texts": [],
            "models": [],
        }
        for i in range(len(g.lengths))
    ]
    return {"deletions": [], "entities": entities}


class _TruthPoses(msgspec.Struct):
    link_position: list[tuple[float, float, float]] = []
    link_quaternion: list[tuple[float, float, float, float]] = []
    thrust: list[float] = []


_truth = msgspec.json.Decoder(_TruthPoses)
_enc = msgspec.json.Encoder()


class FoxgloveScene:
    """``plant/truth`` payloads in, Foxglove messages out: ``derive(payload, stamp_ns)`` -> [(topic, schema
    name, JSON bytes)]. Without a geometry the scene is left out until one is inferred from the thruster count
    (transforms are always written)."""

    def __init__(
        self,
        geometry: Geometry | None = None,
        *,
        scene_hz: float = 10.0,
        arrow_m_per_n: float = 0.01,
        infer_geometry: bool = True,
    ):
        if not (np.isfinite(scene_hz) and scene_hz > 0):
            raise ValueError(f"foxglove scene_hz must be a positive number, got {scene_hz!r}")
        self.geometry, self.infer_geometry = geometry, infer_geometry and geometry is None
        self.scene_dt_ns, self.arrow = int(1e9 / scene_hz), arrow_m_per_n
        self._last_scene_ns: int | None = None

    def derive(self, payload: bytes, stamp_ns: int) -> list[tuple[str, str, bytes]]:
        try:
            t = _truth.decode(payload)
        except msgspec.DecodeError:
            return []
        n = len(t.link_position)
        if n == 0 or len(t.link_quaternion) != n:
            return []
        truth = {"link_position": t.link_position, "link_quaternion": t.link_quaternion, "thrust": t.thrust}
        transforms = _enc.encode(frame_transforms(truth, stamp_ns))
        out = [(TRANSFORMS_TOPIC, TOPIC_SCHEMAS[TRANSFORMS_TOPIC], transforms)]
        if self.infer_geometry:
            self.infer_geometry = False
            self.geometry = Geometry.from_thruster_count(len(t.thrust))
        g = self.geometry
        last = self._last_scene_ns
        due = last is None or not (last <= stamp_ns < last + self.scene_dt_ns)
        if g is not None and len(g.lengths) == n and due:
            self._last_scene_ns = stamp_ns
            out.append(
                (
                    SCENE_TOPIC,
                    TOPIC_SCHEMAS[SCENE_TOPIC],
                    _enc.encode(scene_update(truth, stamp_ns, g, self.arrow)),
                )
            )
        return out
