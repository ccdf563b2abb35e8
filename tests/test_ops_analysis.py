"""ops.analysis on MCAP files written here with the real recorder (ops.recorder.McapLog) and the real codec,
from signals whose RMSE, maximum error and RMS are known in closed form."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bus import codec, keys
from bus import messages as bm
from ops import analysis as an
from ops.recorder import McapLog

PERIOD = 0.01
N = 400  # 4 s: whole periods of every signal below (periods 1 s, 0.5 s, 2 s)
A_X, C_Z = 0.02, -0.005  # position error: x = A sin(2 pi t), z = C (constant), y = 0
D_PSI, A_PHI = 0.1, 0.03  # orientation error: yaw +0.1 rad across the +-pi cut, roll A cos(4 pi t)
B_Q = 0.04  # joint error: q1 = B sin(pi t), other joints 0
F_AMP, F_CONST, W_THR = 10.0, 2.0, 2 * math.pi  # thrust: f1 = F sin(w t), f2 = F_CONST, others 0
T_Q = 3.0  # joint torque: tau_3 = T_Q (constant)
M_THR = 12


def _quat(phi: float, theta: float, psi: float) -> list[float]:
    return Rotation.from_euler("ZYX", [psi, theta, phi]).as_quat().tolist()


def _hdr(seq: int, tick: int, source: str) -> bm.Header:
    return bm.Header(seq=seq, stamp_ns=round(tick * PERIOD * 1e9), source=source)


def write_run(
    path,
    run_id="ana",
    n=N,
    skip_truth_seq=(),
    mocap_invalid=(),
    finish=True,
    chunk_size=256 * 1024,
    tasks=False,
    law="gsta_adaptive",
):
    """A lockstep run of `n` ticks with the known signals above; returns the McapLog (finished or not)."""
    log = McapLog(path, run_id, chunk_size=chunk_size)
    z9 = [0.0] * 8
    for k in range(n):
        t = k * PERIOD
        psi_d, theta_d = 3.1, 0.05
        pos_d = [1.0 + 0.1 * t, -0.5, -1.0]
        q_d = [0.3 * math.sin(0.5 * t)] * 8
        pos = [pos_d[0] + A_X * math.sin(2 * math.pi * t), pos_d[1], pos_d[2] + C_Z]
        phi = A_PHI * math.cos(4 * math.pi * t)
        q = list(q_d)
        q[0] += B_Q * math.sin(math.pi * t)
        e_pos = [p - d for p, d in zip(pos, pos_d, strict=True)]
        task_error = [e_pos + [phi, 0.0, D_PSI], [2 * x for x in e_pos] + [0.0, 0.0, 2 * D_PSI]]
        task_error = task_error if tasks else []
        seq_truth = k + sum(1 for s in skip_truth_seq if s <= k)  # a publisher that skipped seq numbers
        truth = bm.Truth(
            header=_hdr(seq_truth, k, "plant"),
            tick=k,
            position=pos,
            quaternion=_quat(phi, theta_d, psi_d + D_PSI),
            q=q,
            v=[0.0] * 3,
            omega=[0.0] * 3,
            qdot=z9,
            thrust=[0.0] * M_THR,
            joint_torque=z9,
            link_position=[[0.0, 0.0, -1.0]] * 9,
            link_quaternion=[[0.0, 0.0, 0.0, 1.0]] * 9,
        )
        tel = bm.ControllerTelemetry(
            header=_hdr(k, k, "controller"),
            tick=k,
            law=law,
            observer="ekf",
            sigma=[0.0] * 14,
            k1=[1.0] * 14,
            k2=[2.0] * 14,
            position_d=pos_d,
            quaternion_d=_quat(0.0, theta_d, psi_d),
            q_d=q_d,
            zeta_d=[0.0] * 14,
            position_hat=pos,
            quaternion_hat=[0.0, 0.0, 0.0, 1.0],
            q_hat=q,
            zeta_hat=[0.0] * 14,
            tau=[0.0] * 14,
            wrench_error=[0.0] * 6,
            task_error=task_error,
            compute_ns=100_000 + 1000 * (k % 10),
            budget_ns=10_000_000,
            deadline_misses=0,
            input_age_ns={"mocap/pose": 5_000_000},
        )
        thrust = [0.0] * M_THR
        thrust[0], thrust[1] = F_AMP * math.sin(W_THR * t), F_CONST
        torque = list(z9)
        torque[2] = T_Q
        des = bm.Desired(
            header=_hdr(k, k, "controller"), tick=k, thrust=thrust, joint_torque=torque, joint_reference=z9
        )
        mocap = bm.MocapPose(
            header=_hdr(k, k, "mocap"),
            tick=k,
            frame=k,
            sample_ns=round(t * 1e9),
            valid=k not in mocap_invalid,
            position=pos,
            quaternion=[0.0, 0.0, 0.0, 1.0],
            reason="dropout" if k in mocap_invalid else "",
        )
        clock = bm.ClockTick(header=_hdr(k, k, "plant"), tick=k, sim_ns=round(t * 1e9))
        for suffix, msg in (
            ("clock", clock),
            ("plant/truth", truth),
            ("mocap/pose", mocap),
            ("controller/telemetry", tel),
            ("controller/desired", des),
        ):
            log.write(keys.key(run_id, suffix), codec.encode(msg), recv_ns=k)
    if finish:
        log.finish()
    return log


def _by_hand() -> dict:
    """The expected figures from the closed forms (sums over whole periods)."""
    h = PERIOD
    pos_rmse = math.sqrt((A_X**2 / 2 + C_Z**2) / 3)
    ori_rmse = math.sqrt((A_PHI**2 / 2 + D_PSI**2) / 3)
    q_rmse = math.sqrt(B_Q**2 / 2 / 8)
    thr_rms = math.sqrt((F_AMP**2 / 2 + F_CONST**2) / M_THR)
    # forward differences of F sin(w t) over whole periods (N of them, counting the wrap-around one from the
    # last sample to the first) have mean square (2F/h sin(w h/2))^2 / 2; the log holds the N-1 inner ones
    amp = 2 * F_AMP / h * math.sin(W_THR * h / 2)
    wrap_term = (F_AMP * (math.sin(W_THR * h * N) - math.sin(W_THR * h * (N - 1))) / h) ** 2
    rate_rms = math.sqrt((N * amp**2 / 2 - wrap_term) / ((N - 1) * M_THR))
    return {
        "pos_rmse": pos_rmse,
        "pos_max": max(A_X, abs(C_Z)),
        "ori_rmse": ori_rmse,
        "ori_max": D_PSI,
        "q_rmse": q_rmse,
        "q_max": B_Q,
        "thr_rms": thr_rms,
        "thr_max": F_AMP,
        "thr_rate_rms": rate_rms,
        "tq_rms": math.sqrt(T_Q**2 / 8),
        "tq_rate_rms": 0.0,
    }


def test_exact_rmse_max_and_rms_from_known_signals(tmp_path):
    write_run(tmp_path / "run.mcap")
    m = an.compute_metrics(an.read_mcap(tmp_path / "run.mcap"))
    e = _by_hand()
    tr, inp = m["tracking"], m["inputs"]
    assert m["integrity"]["match"] == "tick" and m["integrity"]["matched_samples"] == N
    assert tr["position"]["rmse"] == pytest.approx(e["pos_rmse"], rel=1e-9)
    assert tr["position"]["max"] == pytest.approx(e["pos_max"], rel=1e-9)
    # yaw 3.2 vs 3.1 crosses the +-pi cut: unwrapped it would be ~2 pi
    assert tr["orientation"]["rmse"] == pytest.approx(e["ori_rmse"], rel=1e-6)
    assert tr["orientation"]["max"] == pytest.approx(e["ori_max"], rel=1e-6)
    assert tr["orientation"]["max_deg"] == pytest.approx(math.degrees(e["ori_max"]), rel=1e-6)
    assert tr["joints"]["rmse"] == pytest.approx(e["q_rmse"], rel=1e-9)
    assert tr["joints"]["max"] == pytest.approx(e["q_max"], rel=1e-9)
    assert inp["thrust"]["rms"] == pytest.approx(e["thr_rms"], rel=1e-9)
    assert inp["thrust"]["max"] == pytest.approx(e["thr_max"], rel=1e-9)
    assert inp["thrust_rate"]["rms"] == pytest.approx(e["thr_rate_rms"], rel=1e-9)
    assert inp["joint_torque"]["rms"] == pytest.approx(e["tq_rms"], rel=1e-12)
    assert inp["joint_torque_rate"]["rms"] == pytest.approx(0.0, abs=1e-12)
    assert m["run"]["period_s"] == pytest.approx(PERIOD, rel=1e-9)
    assert m["run"]["law"] == "gsta_adaptive" and m["source"]["complete"]
    assert m["source"]["messages_read"] == 5 * N


def test_window_restricts_samples(tmp_path):
    write_run(tmp_path / "run.mcap")
    log = an.read_mcap(tmp_path / "run.mcap")
    m = an.compute_metrics(log, window=(1.0, 3.0 - 1e-6))  # two whole periods of x: 1.00 .. 2.99 s
    assert m["integrity"]["matched_samples"] == 200
    assert m["tracking"]["position"]["rmse"] == pytest.approx(_by_hand()["pos_rmse"], rel=1e-9)


def test_integrity_sequence_gaps_mocap_and_timing(tmp_path):
    invalid = set(range(50, 57)) | {100, 300, 301}
    write_run(tmp_path / "run.mcap", skip_truth_seq=(10, 20, 20), mocap_invalid=invalid)
    m = an.compute_metrics(an.read_mcap(tmp_path / "run.mcap"))
    integ = m["integrity"]
    assert integ["topics"]["plant/truth"]["seq_gaps"] == 3
    assert integ["topics"]["controller/desired"]["seq_gaps"] == 0
    assert integ["topics"]["plant/truth"]["missing_ticks"] == 0
    mo = integ["mocap"]
    assert (mo["frames"], mo["valid"], mo["longest_outage_frames"]) == (N, N - len(invalid), 7)
    assert mo["reasons"] == {"dropout": len(invalid)}
    c = m["timing"]["compute_ms"]
    assert c["max"] == pytest.approx(0.109) and c["p50"] == pytest.approx(
        np.percentile([0.1 + 0.001 * (k % 10) for k in range(N)], 50)
    )
    assert m["timing"]["input_age_ms"]["mocap/pose"]["p99"] == pytest.approx(5.0)
    assert m["recorder"]["recorder.summary"]["gaps"] == "3"  # the recorder counted the same gaps


def test_killed_writer_file_is_read_up_to_the_damage(tmp_path):
    path = tmp_path / "killed.mcap"
    log = write_run(path, n=300, finish=False, chunk_size=16 * 1024)  # no summary, no footer; open chunk lost
    size = path.stat().st_size
    assert size > 0
    full = an.read_mcap(path)
    assert not full.complete and 0 < full.messages_read < 5 * 300
    ticks = [mm["tick"] for mm in full.get("plant/truth")]
    assert ticks == list(range(len(ticks)))  # an in-order prefix
    with open(path, "r+b") as f:  # tear the last chunk in half, as a kill during a write would
        f.truncate(size - 5000)
    torn = an.read_mcap(path)
    assert not torn.complete and torn.stop_reason and 0 < torn.messages_read < full.messages_read
    m = an.compute_metrics(torn)
    assert m["source"]["messages_read"] == torn.messages_read and not m["source"]["complete"]
    log._file.close()


def test_main_writes_metrics_report_and_compares_with_the_thesis(tmp_path, capsys):
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        write_run(tmp_path / name / "run.mcap", run_id=name)
    out = tmp_path / "cmp.md"
    rc = an.main(
        [str(tmp_path / "a"), str(tmp_path / "b"), "--thesis", "6.7", "--thesis", "6.8", "--out", str(out)]
    )
    assert rc == 0
    text = capsys.readouterr().out
    metrics = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert metrics["tracking"]["position"]["rmse"] == pytest.approx(_by_hand()["pos_rmse"], rel=1e-9)
    report = tmp_path / "a" / "report"
    for png in ("states.png", "errors.png", "inputs.png", "sigma.png", "gains.png", "timing.png"):
        assert (report / png).stat().st_size > 1000
        assert f"]({png})" in (report / "report.md").read_text()
    cmp_text = out.read_text()
    assert cmp_text in text
    row = next(line for line in cmp_text.splitlines() if line.startswith("| AGSTA (a)"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    # ours in degrees beside Table 6.7's AGSTA position figures: 0.0096 m RMSE, 0.1021 m maximum
    assert cells[1] == "Position" and float(cells[2]) == pytest.approx(_by_hand()["pos_rmse"], abs=1e-4)
    assert float(cells[3]) == 0.0096 and float(cells[5]) == 0.1021
    ori = cmp_text.splitlines()[cmp_text.splitlines().index(row) + 1]
    assert float(ori.split("|")[4]) == pytest.approx(math.degrees(0.0134), abs=1e-4)
    assert "| AGSTA (b) |" in cmp_text and "3.3061" in cmp_text  # Table 6.8's AGSTA tau_thr


def test_bad_input_is_refused_with_a_named_error(tmp_path, capsys):
    assert an.main([str(tmp_path / "missing.mcap")]) == 2
    assert "missing.mcap" in capsys.readouterr().err
    write_run(tmp_path / "run.mcap", n=10)
    assert an.main([str(tmp_path / "run.mcap"), "--thesis", "9.9", "--no-report"]) == 2
    assert "9.9" in capsys.readouterr().err
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap at all")
    with pytest.raises(ValueError, match="junk.mcap"):
        an.read_mcap(tmp_path / "junk.mcap")
    with pytest.raises(ValueError, match="match method"):
        an.match([], [], "nearest")


def test_srmtp_task_errors_are_reported_per_task(tmp_path):
    write_run(tmp_path / "run.mcap", tasks=True)
    tasks = an.compute_metrics(an.read_mcap(tmp_path / "run.mcap"))["tracking"]["tasks"]
    e = _by_hand()
    assert len(tasks) == 2
    assert tasks[0]["position"]["rmse"] == pytest.approx(e["pos_rmse"], rel=1e-9)
    assert tasks[1]["position"]["rmse"] == pytest.approx(2 * e["pos_rmse"], rel=1e-9)
    assert tasks[0]["orientation"]["rmse"] == pytest.approx(e["ori_rmse"], rel=1e-9)
    assert tasks[1]["orientation"]["max"] == pytest.approx(2 * D_PSI, rel=1e-9)


def test_ops_run_with_rerun_save_gives_mcap_rrd_and_a_report_that_reanalysis_reproduces(tmp_path):
    import os
    import subprocess
    import sys

    cfg = tmp_path / "xdg"
    env = {**os.environ, "XDG_CONFIG_HOME": str(cfg)}
    rerun = str(Path(sys.executable).with_name("rerun"))
    subprocess.run([rerun, "analytics", "disable"], env=env, check=True, capture_output=True, timeout=60)
    # the scenario after `--rerun save` is the scenario, not the .rrd's name (issue 11)
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "ops",
            "run",
            "--duration",
            "2",
            "--out",
            str(tmp_path / "runs"),
            "--quiet",
            "--rerun",
            "save",
            "inspection_2020_short",
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    run_dir = next((tmp_path / "runs").iterdir())
    assert run_dir.name.startswith("inspection_2020_short-") and not Path("inspection_2020_short").exists()
    assert (run_dir / "run.mcap").stat().st_size > 0
    v = subprocess.run(
        [rerun, "rrd", "verify", str(run_dir / "run.rrd")],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert v.returncode == 0, v.stderr
    for png in ("states.png", "errors.png", "inputs.png", "sigma.png", "timing.png"):
        assert (run_dir / "report" / png).stat().st_size > 1000
    first = json.loads((run_dir / "metrics.json").read_text())
    assert first["integrity"]["matched_samples"] >= 150  # 2 s at 100 Hz, lockstep: matched by tick
    assert an.main([str(run_dir), "--no-report"]) == 0
    again = json.loads((run_dir / "metrics.json").read_text())
    assert again["tracking"] == first["tracking"] and again["inputs"] == first["inputs"]


def test_run_without_controller_output_and_unset_references(tmp_path, capsys):
    log = McapLog(tmp_path / "run.mcap", "bare")
    for k in range(20):
        h = bm.Header(seq=k, stamp_ns=k * 10_000_000, source="plant")
        tick = bm.ClockTick(header=h, tick=k, sim_ns=k * 10_000_000)
        log.write(keys.key("bare", "clock"), codec.encode(tick))
    log.finish()
    assert an.main([str(tmp_path)]) == 0  # a run that died before the controller spoke still gets a report
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["tracking"]["position"]["rmse"] is None and m["inputs"] == {} and m["timing"] == {}
    assert "0 matched samples" in capsys.readouterr().out
    assert np.isnan(an.euler_zyx([[0.0, 0.0, 0.0, 0.0]])).all()  # an unset (zero) reference has no angles
    write_run(tmp_path / "b.mcap", n=40)
    runlog = an.read_mcap(tmp_path / "b.mcap")
    for msg in runlog.get("controller/telemetry")[:10]:
        msg["quaternion_d"] = [0.0, 0.0, 0.0, 0.0]
    integ = an.compute_metrics(runlog)["integrity"]
    assert (integ["matched_samples"], integ["unusable_samples"]) == (40, 10)
