"""What the Rerun monitor draws and how it lays it out: link capsules and thruster arrows from a vehicle
description (pure geometry, tested against the link kinematics; in the world frame, and in each link's own
frame for the monitor's entity tree), and the viewer blueprint."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

_Y90 = Rotation.from_euler("y", 90, degrees=True)  # capsule axis z -> link axis x


@dataclass(frozen=True)
class Geometry:
    """What the 3D view needs of a vehicle description: per link length and radius; per thruster its link
    (0-based), position along the link x axis [m] and unit direction (link frame)."""

    lengths: tuple[float, ...]
    radii: tuple[float, ...]
    thruster_link: tuple[int, ...] = ()
    thruster_x: tuple[float, ...] = ()
    thruster_dir: tuple[tuple[float, float, float], ...] = ()
    base: int = 0  # 0-based index of the base link (the mocap markers' link)

    @classmethod
    def from_description(cls, desc) -> Geometry:
        return cls(
            tuple(lk.length_m for lk in desc.links),
            tuple(lk.radius_m for lk in desc.links),
            tuple(t.link - 1 for t in desc.thrusters),
            tuple(t.position_m for t in desc.thrusters),
            tuple(tuple(t.direction) for t in desc.thrusters),
            desc.base_link - 1,
        )

    @classmethod
    def from_name(cls, model: str, base_link: int | None = None) -> Geometry:
        import vehicle

        return cls.from_description(vehicle.by_name(model, base_link))

    @classmethod
    def from_thruster_count(cls, n: int) -> Geometry | None:
        """The vehicle told by its thruster count (12: the 2020 robot, 7: the 2016 one), else None: what a
        log without its scenario still says."""
        model = {12: "eelume_2020", 7: "eelume_2016"}.get(int(n))
        return cls.from_name(model) if model else None


def geometry_from_scenario(scenario: dict) -> Geometry | None:
    """The plant's geometry from a resolved scenario's ``[vehicle]`` (plant_model, else model)."""
    v = scenario.get("vehicle") or {}
    model = v.get("plant_model") or v.get("model")
    return Geometry.from_name(model, v.get("base_link")) if model else None


def link_capsules(pos: np.ndarray, quat: np.ndarray, g: Geometry):
    """Rerun capsules (start point, quaternion [x, y, z, w], length) of links centred at `pos` (n, 3) with
    orientations `quat` (n, 4): a capsule runs from its start along its own z axis, so it is turned onto the
    link's x axis, shortened by a radius at each end (its caps), and starts one radius inside the back end."""
    rot = Rotation.from_quat(quat)
    lengths, radii = np.asarray(g.lengths, float), np.asarray(g.radii, float)
    half = np.maximum(lengths / 2 - radii, 0.0)
    start = pos - rot.apply([1.0, 0.0, 0.0]) * half[:, None]
    return start, (rot * _Y90).as_quat(), 2 * half


def thruster_arrows(pos: np.ndarray, quat: np.ndarray, length: np.ndarray, g: Geometry):
    """(origins, vectors) of one arrow per thruster: from its point on its link along its direction, `length`
    metres long (signed: reverse thrust points backwards)."""
    li = np.asarray(g.thruster_link, int)
    rot = Rotation.from_quat(np.asarray(quat, float)[li])
    local = np.zeros((len(li), 3))
    local[:, 0] = g.thruster_x
    origins = np.asarray(pos, float)[li] + rot.apply(local)
    return origins, rot.apply(np.asarray(g.thruster_dir, float)) * np.asarray(length, float)[:, None]


def local_capsule(g: Geometry, i: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Link `i`'s capsule in its own frame (origin at the link centre, x along the link): (start point,
    quaternion [x, y, z, w] turning the capsule's z axis onto x, length between the cap centres); the same
    shape as `link_capsules` (world frame) once the link's transform is applied."""
    half = max(g.lengths[i] / 2 - g.radii[i], 0.0)
    return np.array([-half, 0.0, 0.0]), _Y90.as_quat(), 2 * half


def local_thrusters(g: Geometry) -> dict[int, tuple[list[int], np.ndarray, np.ndarray]]:
    """Per link (0-based) that carries thrusters: (the thrusters' indices, their points (k, 3) and unit
    directions (k, 3) in the link's frame); an arrow is then point + direction * thrust * scale."""
    out: dict[int, tuple[list[int], np.ndarray, np.ndarray]] = {}
    for li in sorted(set(g.thruster_link)):
        idx = [j for j, lk in enumerate(g.thruster_link) if lk == li]
        points = np.array([[g.thruster_x[j], 0.0, 0.0] for j in idx])
        out[li] = (idx, points, np.array([g.thruster_dir[j] for j in idx], float))
    return out


def blueprint():
    """3D view and event log on the left; tabs of time series on the right (a ``rerun.blueprint.Blueprint``;
    rerun is imported here only, so that the recorder's Foxglove scene can use `Geometry` without it)."""
    import rerun.blueprint as rrb

    ts = rrb.TimeSeriesView

    def col(name, *origins):
        return rrb.Vertical(*(ts(origin=o, name=o.removeprefix("plots/")) for o in origins), name=name)

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="world", name="robot (truth) and mocap"),
                rrb.TextLogView(origin="events", name="events"),
                row_shares=[4, 1],
            ),
            rrb.Tabs(
                col("states", "plots/position", "plots/orientation", "plots/joints"),
                col("errors", "plots/error/position", "plots/error/orientation", "plots/error/joints"),
                col("sliding mode", "plots/sigma/base", "plots/sigma/joints", "plots/gains"),
                col(
                    "actuators",
                    "plots/thrusters/desired_n",
                    "plots/thrusters/actual_n",
                    "plots/thrusters/command",
                    "plots/joint_torque",
                ),
                col("timing", "plots/timing", "plots/mocap"),
            ),
            column_shares=[2, 3],
        ),
        collapse_panels=True,
    )
