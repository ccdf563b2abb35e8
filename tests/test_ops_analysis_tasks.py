"""ops.analysis: the SRMTP task metrics of Tables 7.6/7.12 come from truth (the logged link poses), not from
the controller's estimated task errors. MCAP files written with the real recorder and codec; the expected
errors by a second path (vehicle.end_poses / link_poses on the full configurations)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import vehicle
from bus import codec, keys
from bus import messages as bm
from ops import analysis as an
from ops.recorder import McapLog

PERIOD, N = 0.01, 200


def _hdr(k, source):
    return bm.Header(seq=k, stamp_ns=round(k * PERIOD * 1e9), source=source)


def _quat(phi, theta, psi):
    return Rotation.from_euler("ZYX", [psi, theta, phi]).as_quat()


def _configs(k):
    """(truth x, reference x_d) at tick k: the robot off its reference in position, attitude and shape."""
    t = k * PERIOD
    q_d = np.array([0.6, 0.0, 0.6, 0.0, 0.6, 0.0, 0.6, 0.0]) if k < N // 2 else np.full(8, 0.2)
    x_d = np.r_[1.0 + 0.1 * t, -0.5, -1.0, _quat(0.0, 0.05, 0.3 + 0.1 * t), q_d]
    q = q_d + 0.05 * np.sin(2 * math.pi * t + np.arange(8))
    x = np.r_[
        x_d[:3] + [0.02 * math.sin(2 * math.pi * t), 0.01, -0.005],
        _quat(0.03 * math.cos(4 * math.pi * t), 0.07, 0.32 + 0.1 * t),
        q,
    ]
    return x, x_d


def _write(path, plant_name, base_link, wrong_task_error):
    plant = vehicle.build(vehicle.by_name(plant_name, base_link))
    pdata = vehicle.Data(plant)
    log = McapLog(path, "tasks")
    z = [0.0] * 8
    for k in range(N):
        x, x_d = _configs(k)
        p, R = vehicle.link_poses(plant, pdata, x)
        lq = [Rotation.from_matrix(r).as_quat().tolist() for r in R]
        truth = bm.Truth(
            header=_hdr(k, "plant"),
            tick=k,
            position=x[:3].tolist(),
            quaternion=x[3:7].tolist(),
            q=x[7:].tolist(),
            v=[0.0] * 3,
            omega=[0.0] * 3,
            qdot=z,
            thrust=[0.0] * 12,
            joint_torque=z,
            link_position=p.tolist(),
            link_quaternion=lq,
        )
        tel = bm.ControllerTelemetry(
            header=_hdr(k, "controller"),
            tick=k,
            law="gsta_adaptive",
            observer="ekf",
            sigma=[0.0] * 14,
            k1=[],
            k2=[],
            position_d=x_d[:3].tolist(),
            quaternion_d=x_d[3:7].tolist(),
            q_d=x_d[7:].tolist(),
            zeta_d=[0.0] * 14,
            position_hat=x[:3].tolist(),
            quaternion_hat=x[3:7].tolist(),
            q_hat=x[7:].tolist(),
            zeta_hat=[0.0] * 14,
            tau=[0.0] * 14,
            wrench_error=[0.0] * 6,
            task_error=wrong_task_error,
            compute_ns=1000,
            budget_ns=10_000_000,
            deadline_misses=0,
            input_age_ns={},
        )
        for suffix, msg in (("plant/truth", truth), ("controller/telemetry", tel)):
            log.write(keys.key("tasks", suffix), codec.encode(msg), recv_ns=k)
    log.finish()


def _euler(R):
    return an.euler_zyx(Rotation.from_matrix(R).as_quat())[0]


def _expected(model_name, plant_name, base_link):
    """Per sample: front/back/centre of the truth x in the plant, set-points of x_d in the nominal model."""
    plant = vehicle.build(vehicle.by_name(plant_name, base_link))
    nominal = vehicle.build(vehicle.by_name(model_name, base_link))
    pd_, nd_ = vehicle.Data(plant), vehicle.Data(nominal)
    out = {"front": [], "back": [], "centre": []}
    for k in range(N):
        x, x_d = _configs(k)
        (pf, Rf), (pb, Rb) = vehicle.end_poses(plant, pd_, x)
        (pf_d, Rf_d), (pb_d, Rb_d) = vehicle.end_poses(nominal, nd_, x_d)
        p, R = vehicle.link_poses(plant, pd_, x)
        p_d, R_d = vehicle.link_poses(nominal, nd_, x_d)
        for name, a, b in (
            ("front", (pf, Rf), (pf_d, Rf_d)),
            ("back", (pb, Rb), (pb_d, Rb_d)),
            ("centre", (p[4], R[4]), (p_d[4], R_d[4])),
        ):
            out[name].append(np.r_[a[0] - b[0], an.wrap(_euler(a[1]) - _euler(b[1]))])
    return {k: np.asarray(v) for k, v in out.items()}


def _sc(tasks, model, plant="", base_link=5):
    return {
        "controller": {"reference": "srmtp", "tasks": tasks},
        "vehicle": {"model": model, "base_link": base_link, "plant_model": plant},
    }


def test_front_and_back_pose_metrics_come_from_the_logged_link_poses(tmp_path):
    """(2.13), Tables 7.6/7.12: task 1 = front-end pose, task 2 = back-end pose, from plant/truth's link
    poses; the controller's task_error (here deliberately wrong: 1 m, 1 rad) is kept aside as the estimate."""
    _write(tmp_path / "run.mcap", "eelume_2020", 5, [[1.0] * 6, [1.0] * 6])
    sc = _sc("front_back_pose", "eelume_2020")
    m = an.compute_metrics(an.read_mcap(tmp_path / "run.mcap"), scenario=sc)
    tr = m["tracking"]
    assert tr["tasks_source"] == "truth" and len(tr["tasks"]) == 2
    e = _expected("eelume_2020", "eelume_2020", 5)
    for task, end in zip(tr["tasks"], ("front", "back"), strict=True):
        assert task["position"]["rmse"] == pytest.approx(an.rmse(e[end][:, :3]), rel=1e-9)
        assert task["position"]["max"] == pytest.approx(an.max_abs(e[end][:, :3]), rel=1e-9)
        assert task["orientation"]["rmse"] == pytest.approx(an.rmse(e[end][:, 3:]), rel=1e-7)
        max_deg = math.degrees(an.max_abs(e[end][:, 3:]))
        assert task["orientation"]["max_deg"] == pytest.approx(max_deg, rel=1e-7)
        assert 0.005 < task["position"]["rmse"] < 0.2  # a real error, far from the estimate's 1 m
    assert tr["tasks_estimated"][0]["position"]["rmse"] == pytest.approx(1.0)
    # the ends move with the shape: the task errors are not the base's
    assert tr["tasks"][0]["position"]["rmse"] != pytest.approx(tr["position"]["rmse"], rel=0.05)


def test_centre_pitch_yaw_tasks_with_shorter_links_in_the_plant_only(tmp_path):
    """(7.29), Section 7.4.3: task 1 the centre link's pose, tasks 2 and 3 the pitch and yaw of the front and
    back ends; the truth ends use the plant's (Table 7.1) link lengths, the set-points the nominal model's."""
    _write(tmp_path / "run.mcap", "eelume_2016_short", 5, [])
    sc = _sc("centre_pitch_yaw", "eelume_2016", "eelume_2016_short")
    m = an.compute_metrics(an.read_mcap(tmp_path / "run.mcap"), scenario=sc)
    tasks = m["tracking"]["tasks"]
    assert [sorted(t) for t in tasks] == [["orientation", "position"], ["orientation"], ["orientation"]]
    e = _expected("eelume_2016", "eelume_2016_short", 5)
    assert tasks[0]["position"]["rmse"] == pytest.approx(an.rmse(e["centre"][:, :3]), rel=1e-9)
    assert tasks[0]["orientation"]["rmse"] == pytest.approx(an.rmse(e["centre"][:, 3:]), rel=1e-7)
    assert tasks[1]["orientation"]["rmse"] == pytest.approx(an.rmse(e["front"][:, 4:]), rel=1e-7)
    assert tasks[2]["orientation"]["max"] == pytest.approx(an.max_abs(e["back"][:, 4:]), rel=1e-7)
    assert "tasks_estimated" not in m["tracking"]  # the controller logged none


def test_without_a_scenario_the_estimate_is_reported_as_such(tmp_path):
    _write(tmp_path / "run.mcap", "eelume_2020", 5, [[0.1] * 6, [0.2] * 6])
    m = an.compute_metrics(an.read_mcap(tmp_path / "run.mcap"))  # no scenario.json beside it
    assert m["tracking"]["tasks_source"] == "controller estimate"
    assert m["tracking"]["tasks"][1]["position"]["rmse"] == pytest.approx(0.2)
    (tmp_path / "scenario.json").write_text("{not json")
    with pytest.raises(ValueError, match="scenario.json"):
        an.compute_metrics(an.read_mcap(tmp_path / "run.mcap"))


def test_rig_run_truth_task_errors_agree_with_the_controller_given_the_true_state(tmp_path):
    """`ops run task_priority_2020` (lockstep, 6 s, a roll and x step at 0.5 s) with the controller on the
    true state: its task errors (R^T (p_d - p), log3) and ours from the logged link poses (inertial, Euler)
    are two paths to the same position RMSE (the RMSE over all components does not depend on the frame)."""
    import json
    import subprocess
    import sys

    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "ops",
            "run",
            "task_priority_2020",
            "--observer",
            "truth-velocity",
            "--duration",
            "6",
            "--set",
            "reference.times_s=[0.0, 0.5]",
            "--set",
            "reference.x_m=[0.0, 0.2]",
            "--set",
            "reference.roll_deg=[0.0, 8.0]",
            "--set",
            "reference.omega_rad_s=1.0",
            "--out",
            str(tmp_path / "runs"),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    run_dir = next((tmp_path / "runs").iterdir())
    tr = json.loads((run_dir / "metrics.json").read_text())["tracking"]
    assert tr["tasks_source"] == "truth" and len(tr["tasks"]) == len(tr["tasks_estimated"]) == 2
    for ours, est in zip(tr["tasks"], tr["tasks_estimated"], strict=True):
        assert ours["position"]["rmse"] > 0.02  # the step moved the ends by centimetres
        assert ours["position"]["rmse"] == pytest.approx(est["position"]["rmse"], rel=1e-9)
        # Euler differences against log3: near, not equal
        assert ours["orientation"]["rmse"] == pytest.approx(est["orientation"]["rmse"], rel=0.1)
