"""ops.monitor_scene: the 3D view's capsules and thrust arrows against the link and thruster kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rerun.blueprint as rrb
from scipy.spatial.transform import Rotation

from ops import monitor_scene as mon


def test_capsules_span_each_link_from_end_to_end():
    g = mon.Geometry(lengths=(0.6, 1.0, 0.8), radii=(0.1, 0.1, 0.05))
    rng = np.random.default_rng(3)
    pos = rng.normal(size=(3, 3))
    quat = Rotation.random(3, random_state=4).as_quat()
    start, q_cap, length = mon.link_capsules(pos, quat, g)
    r_link, r_cap = Rotation.from_quat(quat), Rotation.from_quat(q_cap)
    x = r_link.apply([1.0, 0.0, 0.0])
    np.testing.assert_allclose(r_cap.apply([0.0, 0.0, 1.0]), x, atol=1e-12)  # capsule axis = link x axis
    radii = np.asarray(g.radii)[:, None]
    back, front = pos - x * np.asarray(g.lengths)[:, None] / 2, pos + x * np.asarray(g.lengths)[:, None] / 2
    np.testing.assert_allclose(start - radii * x, back, atol=1e-12)  # cap sphere reaches the back end
    np.testing.assert_allclose(
        start + r_cap.apply(np.c_[0 * length, 0 * length, length]) + radii * x, front, atol=1e-12
    )


def test_thrust_arrows_start_at_the_thruster_and_point_along_it():
    g = mon.Geometry(
        lengths=(1.0, 1.0),
        radii=(0.1, 0.1),
        thruster_link=(1, 1),
        thruster_x=(0.2, -0.3),
        thruster_dir=((1.0, 0.0, 0.0), (0.0, -1.0, 0.0)),
    )
    pos = np.array([[0.0, 0.0, -1.0], [1.0, 2.0, -1.0]])
    quat = np.array([[0, 0, 0, 1.0], Rotation.from_euler("z", 90, degrees=True).as_quat()])
    origins, vectors = mon.thruster_arrows(pos, quat, np.array([0.1, -0.25]), g)
    np.testing.assert_allclose(origins, [[1.0, 2.2, -1.0], [1.0, 1.7, -1.0]], atol=1e-12)
    np.testing.assert_allclose(vectors, [[0.0, 0.1, 0.0], [-0.25, 0.0, 0.0]], atol=1e-12)
    desc_geometry = mon.Geometry.from_name("eelume_2020")
    assert len(desc_geometry.lengths) == 9 and len(desc_geometry.thruster_link) == 12
    assert math.isclose(sum(desc_geometry.lengths), 6.15, rel_tol=0.01)


def test_blueprint_lays_out_the_3d_view_beside_the_plots():
    bp = mon.blueprint()
    assert isinstance(bp, rrb.Blueprint)
    assert mon.geometry_from_scenario({"vehicle": {"model": "eelume_2016", "base_link": 1}}).base == 0
    assert mon.geometry_from_scenario({}) is None


def test_link_frame_shapes_are_the_world_frame_shapes_once_transformed():
    """The entity tree's capsule and arrows (in each link's frame, under its Transform3D) land where the
    world-frame functions put them."""
    g = mon.Geometry.from_name("eelume_2020")
    rng = np.random.default_rng(5)
    pos = rng.normal(size=(9, 3))
    quat = Rotation.random(9, random_state=6).as_quat()
    thrust = rng.normal(scale=20.0, size=len(g.thruster_link))
    start_w, q_w, length_w = mon.link_capsules(pos, quat, g)
    for i in range(9):
        start, q_cap, length = mon.local_capsule(g, i)
        r = Rotation.from_quat(quat[i])
        np.testing.assert_allclose(pos[i] + r.apply(start), start_w[i], atol=1e-12)
        np.testing.assert_allclose(
            (r * Rotation.from_quat(q_cap)).as_matrix(), Rotation.from_quat(q_w[i]).as_matrix(), atol=1e-12
        )
        assert length == pytest.approx(length_w[i])
    origins_w, vectors_w = mon.thruster_arrows(pos, quat, thrust * 0.01, g)
    seen = []
    for li, (idx, points, dirs) in mon.local_thrusters(g).items():
        r = Rotation.from_quat(quat[li])
        np.testing.assert_allclose(pos[li] + r.apply(points), origins_w[idx], atol=1e-12)
        np.testing.assert_allclose(r.apply(dirs * (thrust[idx] * 0.01)[:, None]), vectors_w[idx], atol=1e-12)
        seen += idx
    assert sorted(seen) == list(range(len(g.thruster_link)))
