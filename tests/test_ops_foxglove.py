"""ops.foxglove through the real recorder: the /foxglove/* channels of a log of the real plant exist with
Foxglove's schema names, every message validates against the JSON Schema the file declares, the frames are
the logged link poses and the link capsules meet at the joints; the thrust arrows agree with the Rerun
monitor's world-frame arrows (a second path); the shipped layout names only topics a log has."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import jsonschema
import msgspec
import numpy as np
import pytest
from log_helpers import write_plant_log
from mcap.reader import make_reader
from scipy.spatial.transform import Rotation

import vehicle
from ops import foxglove as fx
from ops.monitor_scene import Geometry, thruster_arrows

LAYOUT = Path(__file__).resolve().parents[1] / "ops" / "foxglove_layout.json"


@pytest.fixture(scope="module")
def plant_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("fox") / "run.mcap"
    truths = write_plant_log(path, n=60, scene_hz=20.0)
    by_topic = defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            by_topic[channel.topic].append((schema, channel, message))
    return path, truths, by_topic


def _pose(t: dict) -> tuple[np.ndarray, Rotation]:
    tr, q = t["translation"], t["rotation"]
    return np.array([tr["x"], tr["y"], tr["z"]]), Rotation.from_quat([q["x"], q["y"], q["z"], q["w"]])


def test_channels_have_foxglove_schemas_and_every_message_validates(plant_log):
    _, truths, by_topic = plant_log
    assert len(by_topic[fx.TRANSFORMS_TOPIC]) == len(truths)  # one per truth message
    assert len(by_topic[fx.SCENE_TOPIC]) == len(truths) // 5  # 20 Hz of a 100 Hz stamp clock
    for topic, name in fx.TOPIC_SCHEMAS.items():
        for schema, channel, message in by_topic[topic]:
            assert (schema.name, schema.encoding, channel.message_encoding) == (name, "jsonschema", "json")
            jsonschema.validate(json.loads(message.data), json.loads(schema.data))
    with pytest.raises(jsonschema.ValidationError):  # the schema does check: a rotation without w fails
        bad = msgspec.to_builtins(
            fx.frame_transforms({"link_position": [[0, 0, 0]], "link_quaternion": [[0, 0, 0, 1]]}, 0)
        )
        del bad["transforms"][0]["rotation"]["w"]
        jsonschema.validate(bad, fx.SCHEMAS["foxglove.FrameTransforms"])


def test_frames_are_the_logged_link_poses_at_the_same_log_time(plant_log):
    _, truths, by_topic = plant_log
    truth_time = {m.log_time: json.loads(m.data) for _, _, m in by_topic["/plant/truth"]}
    for _, _, m in by_topic[fx.TRANSFORMS_TOPIC]:
        truth = truth_time[m.log_time]
        msg = json.loads(m.data)
        assert [t["child_frame_id"] for t in msg["transforms"]] == [f"link{i}" for i in range(1, 10)]
        for t, p, q in zip(msg["transforms"], truth["link_position"], truth["link_quaternion"], strict=True):
            assert t["parent_frame_id"] == "world"
            assert [t["translation"][c] for c in "xyz"] == p
            assert [t["rotation"][c] for c in "xyzw"] == q
            assert t["timestamp"]["sec"] * 10**9 + t["timestamp"]["nsec"] == truth["header"]["stamp_ns"]


def test_capsules_meet_at_the_joints_and_arrows_match_the_world_frame_arrows(plant_log):
    _, truths, by_topic = plant_log
    g = Geometry.from_description(vehicle.eelume_2020())
    transforms = {m.log_time: json.loads(m.data)["transforms"] for _, _, m in by_topic[fx.TRANSFORMS_TOPIC]}
    truth_time = {m.log_time: json.loads(m.data) for _, _, m in by_topic["/plant/truth"]}
    checked, longest = 0, 0.0
    for _, _, m in by_topic[fx.SCENE_TOPIC]:
        poses = [_pose(t) for t in transforms[m.log_time]]
        entities = json.loads(m.data)["entities"]
        ends = []
        for (p, rot), e, r, length in zip(poses, entities, g.radii, g.lengths, strict=True):
            assert e["frame_locked"] and e["frame_id"] == e["id"]
            xs = sorted(s["pose"]["position"]["x"] for s in e["spheres"])
            assert xs[1] + r == pytest.approx(max(length / 2, r)) and xs[0] == -xs[1]  # spans the link
            cyl = e["cylinders"][0]
            axis = Rotation.from_quat([cyl["pose"]["orientation"][c] for c in "xyzw"]).apply([0, 0, 1])
            np.testing.assert_allclose(axis, [1, 0, 0], atol=1e-12)  # along the link
            assert cyl["size"]["z"] + 2 * r == pytest.approx(max(length, 2 * r))  # a joint module: a ball
            ends.append((p - rot.apply([length / 2, 0, 0]), p + rot.apply([length / 2, 0, 0])))
        for (_, front), (back, _) in zip(ends[:-1], ends[1:], strict=True):
            np.testing.assert_allclose(front, back, atol=1e-9)  # link i's front end is link i+1's back end
        # arrows: tail and tip in the world frame = the monitor's world-frame arrows
        truth = truth_time[m.log_time]
        pos, quat = np.array(truth["link_position"]), np.array(truth["link_quaternion"])
        origins, vectors = thruster_arrows(pos, quat, np.array(truth["thrust"]) * 0.01, g)
        got_o, got_v = [], []
        for (p, rot), e in zip(poses, entities, strict=True):
            for a in e["arrows"]:
                q = Rotation.from_quat([a["pose"]["orientation"][c] for c in "xyzw"])
                tail = np.array([a["pose"]["position"][c] for c in "xyz"])
                got_o.append(p + rot.apply(tail))
                got_v.append(rot.apply(q.apply([a["shaft_length"] + a["head_length"], 0, 0])))
        order = np.argsort(np.asarray(g.thruster_link), kind="stable")  # entities list arrows link by link
        np.testing.assert_allclose(got_o, origins[order], atol=1e-9)
        np.testing.assert_allclose(got_v, vectors[order], atol=1e-9)
        longest = max(longest, float(np.abs(vectors).max()))
        checked += 1
    assert checked >= 10 and longest > 0.05  # the thrusters were on


def test_layout_names_only_topics_a_log_has(plant_log):
    _, _, by_topic = plant_log
    layout = json.loads(LAYOUT.read_text())
    text = json.dumps(layout)
    named = {t for t in set(by_topic) if f'"{t}' in text or f"{t}." in text}
    assert {fx.TRANSFORMS_TOPIC, fx.SCENE_TOPIC, "/plant/truth"} <= named
    import re

    topic = r"(/[a-z_]+/[a-z_]+)"
    referenced = set(re.findall('"' + topic, text)) | set(re.findall(topic + r"\.", text))
    assert referenced and referenced <= set(by_topic), referenced - set(by_topic)


@pytest.mark.slow
def test_a_real_run_s_log_carries_the_foxglove_channels_the_scenario_and_its_status(tmp_path):
    """`ops run` (real processes, real Zenoh): the recorder process writes the /foxglove channels from the
    scenario's vehicle, attaches the resolved scenario and the launcher's status; no topic has the run id."""
    import subprocess
    import sys

    from ops.recorder import read_attachment, read_messages

    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "ops",
            "run",
            "inspection_2020_short",
            "--duration",
            "1",
            "--out",
            str(tmp_path),
            "--no-report",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    run_dir = next(tmp_path.iterdir())
    log = run_dir / "run.mcap"
    msgs = list(read_messages(log))
    topics = {m.topic for m in msgs}
    assert all(t.startswith("/") and run_dir.name not in t for t in topics)
    truth = [m for m in msgs if m.topic == "/plant/truth"]
    assert len(truth) >= 100 and len([m for m in msgs if m.topic == fx.TRANSFORMS_TOPIC]) == len(truth)
    assert len([m for m in msgs if m.topic == fx.SCENE_TOPIC]) >= 10  # 10 Hz of 1 s
    resolved = json.loads((run_dir / "scenario.json").read_text())
    assert json.loads(read_attachment(log, "scenario.json")) == resolved
    status = json.loads(read_attachment(log, "status.json"))
    assert status["known"] == "true" and status["ok"] == "true" and status["exit_code"] == "0"


def test_deferred_foxglove_messages_wait_for_an_idle_recorder(tmp_path, monkeypatch):
    """The recorder process defers the Foxglove channels (the bus's messages first): they are made one truth
    message at a time while nothing waits, the rest at finish(); beyond MAX_PENDING the oldest are dropped
    and counted."""
    from bus import codec, keys
    from ops import recorder
    from tests.test_ops_recorder import tick_messages

    def run(path, n):
        log = recorder.McapLog(
            path, "d1", foxglove=fx.FoxgloveScene(Geometry.from_name("eelume_2020")), defer_derived=True
        )
        for k in range(n):
            for suffix, msg in tick_messages(k):
                log.write(keys.key("d1", suffix), codec.encode(msg))
        return log

    log = run(tmp_path / "a.mcap", 20)
    assert log.pending == 20 and log.derived == {}
    assert log.derive_pending() == 19 and log.derived[fx.TRANSFORMS_TOPIC] == 1  # one at a time
    summary = log.finish()
    assert summary["derived"][fx.TRANSFORMS_TOPIC] == 20 and summary["derived_skipped"] == 0
    monkeypatch.setattr(recorder, "MAX_PENDING", 5)
    summary = run(tmp_path / "b.mcap", 12).finish()
    assert summary["derived"][fx.TRANSFORMS_TOPIC] == 5 and summary["derived_skipped"] == 7
    assert summary["messages"] == 12 * 7  # the bus's messages are all there
