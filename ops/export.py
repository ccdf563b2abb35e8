"""A run's log as ROS 2 messages: ``ops export RUN --ros2 OUT.mcap`` (docs/analysis.md "ROS 2 export").

One MCAP file with profile ``ros2``, CDR messages and ``ros2msg`` schemas (what rosbag2's MCAP storage writes;
``ros2 bag play OUT.mcap``, rosbags and Foxglove read it). Serialization and message definitions come from
``rosbags`` (the optional extra ``[ros2]``); the file is written with ``mcap``. Topics:

- ``/tf`` (tf2_msgs/msg/TFMessage) from plant/truth: world -> link1..link9, the link centres' poses;
- ``/joint_states`` (sensor_msgs/msg/JointState) from plant/truth: q [rad], qdot [rad/s], joint_torque [Nm];
- ``/base_pose`` (geometry_msgs/msg/PoseStamped, frame world) from plant/truth: the base link's pose;
- ``/mocap/pose`` (PoseStamped, world) from mocap/pose: valid frames only, stamped at their exposure;
- ``/reference/pose`` (PoseStamped, world) from controller/telemetry: position_d, quaternion_d;
- ``/base_wrench`` (geometry_msgs/msg/WrenchStamped, frame link<base>) from controller/telemetry: tau[:6],
  the commanded base wrench [N; Nm] in the base link's body frame.

Stamps (header.stamp and the MCAP log time) are the messages' ``header.stamp_ns`` (sim time in lockstep), as
in the rig's own log. Joint names are ``joint1`` .. ``joint8`` (the thesis's numbering), link frames
``link1`` .. ``link9`` as in the Foxglove channels (ops.foxglove).
"""

from __future__ import annotations

import json
from pathlib import Path

from mcap.writer import CompressionType, Writer

from ops import analysis as an
from ops.foxglove import WORLD, link_frame

INSTALL_HINT = "the ROS 2 export needs the optional extra: pip install 'aiauv-rig[ros2]' (rosbags)"
TYPES = {
    "/tf": "tf2_msgs/msg/TFMessage",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/base_pose": "geometry_msgs/msg/PoseStamped",
    "/mocap/pose": "geometry_msgs/msg/PoseStamped",
    "/reference/pose": "geometry_msgs/msg/PoseStamped",
    "/base_wrench": "geometry_msgs/msg/WrenchStamped",
}


def _typestore():
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:
        raise RuntimeError(INSTALL_HINT) from exc
    return get_typestore(Stores.ROS2_HUMBLE)


def _base_link(log: an.RunLog) -> int:
    """The base link (1-based) of the logged run: the scenario's [vehicle] base_link, else the model's own."""
    from ops.monitor_scene import Geometry, geometry_from_scenario
    from ops.recorder import read_attachment

    data = read_attachment(log.path, "scenario.json")
    g = None
    if data:
        try:
            g = geometry_from_scenario(json.loads(data))
        except (ValueError, KeyError):
            g = None
    if g is None:
        truth = log.get(an.TRUTH)
        g = Geometry.from_thruster_count(len(truth[0].get("thrust") or [])) if truth else None
    return g.base + 1 if g is not None else 1


class _Ros:
    """Message builders over a rosbags typestore."""

    def __init__(self, ts):
        self.ts = ts
        t = ts.types
        self.Time, self.Header = t["builtin_interfaces/msg/Time"], t["std_msgs/msg/Header"]
        self.Vector3, self.Quaternion = t["geometry_msgs/msg/Vector3"], t["geometry_msgs/msg/Quaternion"]
        self.Point, self.Pose = t["geometry_msgs/msg/Point"], t["geometry_msgs/msg/Pose"]
        self.Transform, self.TransformStamped = (
            t["geometry_msgs/msg/Transform"],
            t["geometry_msgs/msg/TransformStamped"],
        )
        self.TFMessage, self.JointState = t["tf2_msgs/msg/TFMessage"], t["sensor_msgs/msg/JointState"]
        self.PoseStamped, self.Wrench = t["geometry_msgs/msg/PoseStamped"], t["geometry_msgs/msg/Wrench"]
        self.WrenchStamped = t["geometry_msgs/msg/WrenchStamped"]

    def header(self, ns: int, frame: str):
        sec, nsec = divmod(max(0, int(ns)), 1_000_000_000)
        return self.Header(stamp=self.Time(sec=sec, nanosec=nsec), frame_id=frame)

    def quat(self, q):
        return self.Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))

    def vec(self, v):
        return self.Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def pose(self, ns: int, p, q):
        return self.PoseStamped(
            header=self.header(ns, WORLD),
            pose=self.Pose(
                position=self.Point(x=float(p[0]), y=float(p[1]), z=float(p[2])), orientation=self.quat(q)
            ),
        )


def ros2_messages(log: an.RunLog, ts) -> list[tuple[int, str, object]]:
    """(stamp [ns], topic, rosbags message) of every exported message, in stamp order."""
    import numpy as np

    r = _Ros(ts)
    out: list[tuple[int, str, object]] = []
    stamp = lambda m: int(m["header"]["stamp_ns"])  # noqa: E731
    joints = None
    for m in log.get(an.TRUTH):
        ns = stamp(m)
        tfs = [
            r.TransformStamped(
                header=r.header(ns, WORLD),
                child_frame_id=link_frame(i),
                transform=r.Transform(translation=r.vec(p), rotation=r.quat(q)),
            )
            for i, (p, q) in enumerate(zip(m["link_position"], m["link_quaternion"], strict=True))
        ]
        out.append((ns, "/tf", r.TFMessage(transforms=tfs)))
        joints = joints or [f"joint{i + 1}" for i in range(len(m["q"]))]
        out.append(
            (
                ns,
                "/joint_states",
                r.JointState(
                    header=r.header(ns, ""),
                    name=joints,
                    position=np.asarray(m["q"], float),
                    velocity=np.asarray(m["qdot"], float),
                    effort=np.asarray(m["joint_torque"], float),
                ),
            )
        )
        out.append((ns, "/base_pose", r.pose(ns, m["position"], m["quaternion"])))
    for m in log.get(an.MOCAP):
        if m.get("valid"):
            ns = int(m["sample_ns"])
            out.append((ns, "/mocap/pose", r.pose(ns, m["position"], m["quaternion"])))
    base = link_frame(_base_link(log) - 1)
    for m in log.get(an.TELEMETRY):
        ns = stamp(m)
        out.append((ns, "/reference/pose", r.pose(ns, m["position_d"], m["quaternion_d"])))
        tau = m["tau"]
        out.append(
            (
                ns,
                "/base_wrench",
                r.WrenchStamped(
                    header=r.header(ns, base), wrench=r.Wrench(force=r.vec(tau[0:3]), torque=r.vec(tau[3:6]))
                ),
            )
        )
    out.sort(key=lambda x: x[0])
    return out


def export_ros2(run: str | Path, out_path: str | Path) -> dict[str, int]:
    """Write the ROS 2 MCAP of `run` (a run directory or an MCAP file) to `out_path`; the message count per
    topic. RuntimeError when rosbags is not installed, ValueError for a missing or unreadable log."""
    ts = _typestore()
    log = an.read_mcap(an.find_mcap(run))
    msgs = ros2_messages(log, ts)
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    counts: dict[str, int] = {}
    with open(out_path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="aiauv-rig ops.export")
        channels: dict[str, int] = {}
        for topic, msgtype in TYPES.items():
            msgdef = ts.generate_msgdef(msgtype, ros_version=2)[0]
            sid = w.register_schema(msgtype, "ros2msg", msgdef.encode())
            channels[topic] = w.register_channel(topic, "cdr", sid)
        w.add_metadata(
            "aiauv.export",
            {
                "source": str(log.path),
                "run_id": log.run_id,
                "stamps": "header.stamp_ns of the rig's messages",
            },
        )
        for ns, topic, msg in msgs:
            data = bytes(ts.serialize_cdr(msg, TYPES[topic]))
            w.add_message(
                channels[topic], log_time=ns, publish_time=ns, data=data, sequence=counts.get(topic, 0)
            )
            counts[topic] = counts.get(topic, 0) + 1
        w.finish()
    return counts
