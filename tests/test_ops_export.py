"""ops.export: ``ops export RUN --ros2 OUT.mcap`` on a log of the real plant, read back with rosbags' reader
(the ROS 2 side's own deserializer) and compared with the rig's log, field by field."""

from __future__ import annotations

import numpy as np
import pytest
from log_helpers import write_plant_log
from mcap.reader import make_reader

from ops import analysis as an
from ops import cli

pytest.importorskip("rosbags", reason="the ROS 2 export needs the extra [ros2] (pip install -e '.[ros2]')")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = tmp_path_factory.mktemp("ros2")
    write_plant_log(d / "run" / "run.mcap", n=40)
    out = d / "out" / "ros2.mcap"
    assert cli.main(["export", str(d / "run"), "--ros2", str(out)]) == 0
    return an.read_mcap(d / "run" / "run.mcap"), out


def _read(path):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    got: dict[str, list] = {}
    with Reader(path) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, t, raw in reader.messages():
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            got.setdefault(conn.topic, []).append((t, msg))
    return types, got


def _ns(header) -> int:
    return header.stamp.sec * 10**9 + header.stamp.nanosec


def test_rosbags_reads_every_topic_with_its_ros2_type(exported):
    log, out = exported
    types, got = _read(out)
    pose = "geometry_msgs/msg/PoseStamped"
    assert types == {
        "/tf": "tf2_msgs/msg/TFMessage",
        "/joint_states": "sensor_msgs/msg/JointState",
        "/base_pose": pose,
        "/mocap/pose": pose,
        "/reference/pose": pose,
        "/base_wrench": "geometry_msgs/msg/WrenchStamped",
    }
    n = len(log.get("plant/truth"))
    assert n == 40 and len(got["/tf"]) == len(got["/joint_states"]) == len(got["/base_pose"]) == n
    assert len(got["/mocap/pose"]) == sum(1 for m in log.get("mocap/pose") if m["valid"]) == 36
    with open(out, "rb") as f:
        assert make_reader(f).get_header().profile == "ros2"


def test_values_are_the_rig_log_s(exported):
    log, out = exported
    _, got = _read(out)
    for truth, (t, tf), (_, js), (_, pose) in zip(
        log.get("plant/truth"), got["/tf"], got["/joint_states"], got["/base_pose"], strict=True
    ):
        stamp = truth["header"]["stamp_ns"]
        assert t == stamp and _ns(tf.transforms[0].header) == stamp and _ns(js.header) == stamp
        assert [x.child_frame_id for x in tf.transforms] == [f"link{i}" for i in range(1, 10)]
        assert all(x.header.frame_id == "world" for x in tf.transforms)
        for x, p, q in zip(tf.transforms, truth["link_position"], truth["link_quaternion"], strict=True):
            tr, rot = x.transform.translation, x.transform.rotation
            assert [tr.x, tr.y, tr.z] == p and [rot.x, rot.y, rot.z, rot.w] == q
        assert list(js.name) == [f"joint{i}" for i in range(1, 9)]
        np.testing.assert_array_equal(js.position, truth["q"])
        np.testing.assert_array_equal(js.velocity, truth["qdot"])
        np.testing.assert_array_equal(js.effort, truth["joint_torque"])
        o = pose.pose.orientation
        assert [pose.pose.position.x, pose.pose.position.y, pose.pose.position.z] == truth["position"]
        assert [o.x, o.y, o.z, o.w] == truth["quaternion"]
    tels = log.get("controller/telemetry")
    for tel, (_, w), (_, ref) in zip(tels, got["/base_wrench"], got["/reference/pose"], strict=True):
        assert w.header.frame_id == "link5"  # the 2020 robot's base link, in whose frame tau is
        assert [
            w.wrench.force.x,
            w.wrench.force.y,
            w.wrench.force.z,
            w.wrench.torque.x,
            w.wrench.torque.y,
            w.wrench.torque.z,
        ] == tel["tau"][:6]
        assert [ref.pose.position.x, ref.pose.position.y, ref.pose.position.z] == tel["position_d"]
    valid = [m for m in log.get("mocap/pose") if m["valid"]]
    assert [_ns(p.header) for _, p in got["/mocap/pose"]] == [m["sample_ns"] for m in valid]


def test_a_missing_log_is_named_and_exits_2(tmp_path, capsys):
    assert cli.main(["export", str(tmp_path / "nope"), "--ros2", str(tmp_path / "o.mcap")]) == 2
    assert "nope" in capsys.readouterr().err
    assert not (tmp_path / "o.mcap").exists()
    assert cli.main(["export", str(tmp_path)]) == 2  # no format chosen
