"""controller.ekf: velocities recovered from noisy poses, outliers gated, missing data tolerated."""

import dataclasses

import numpy as np
import pytest

from controller.ekf import Ekf, EkfParams
from controller.so3 import exp3, matrix_to_quat, quat_to_matrix

DT = 0.01
# a filter tuned for these tests' noise (2 mm, 5 mrad, 2 mrad) and their slow motion
SLOW = EkfParams(
    position_std_m=0.002,
    orientation_std_rad=0.005,
    joint_std_rad=0.002,
    linear_accel_std=0.5,
    angular_accel_std=0.5,
    joint_accel_std=1.0,
)


def truth(duration, v, w, qd_amp=0.3, qd_freq=0.5, substeps=10):
    """Constant body twist (v, w) for the base, q_i = A sin(W t + i) for the joints; samples every DT."""
    R = np.eye(3)
    p = np.array([0.0, 0.0, -1.0])
    out = []
    h = DT / substeps
    phase = np.arange(8)
    for k in range(int(round(duration / DT)) + 1):
        t = k * DT
        q = qd_amp * np.sin(qd_freq * t + phase)
        qd = qd_amp * qd_freq * np.cos(qd_freq * t + phase)
        out.append((t, p.copy(), R.copy(), q, qd))
        for _ in range(substeps):
            p = p + h * (R @ exp3(0.5 * h * w)) @ v
            R = R @ exp3(h * w)
    return out


def run(samples, ekf, rng, pos_std=0.002, ori_std=0.005, q_std=0.002, outliers=None, drop=()):
    est = []
    for k, (t, p, R, q, _) in enumerate(samples):
        if k > 0:
            ekf.predict(DT)
        Rn = R @ exp3(rng.normal(0, ori_std, 3))
        ekf.update_orientation(matrix_to_quat(Rn))
        ekf.update_joints(q + rng.normal(0, q_std, 8))
        if not any(a <= t < b for a, b in drop):
            z = p + rng.normal(0, pos_std, 3)
            if outliers and k in outliers:
                z = z + outliers[k]
            ekf.update_position(z)
        est.append((ekf.position.copy(), ekf.rotation, ekf.zeta.copy()))
    return est


V = np.array([0.15, -0.05, 0.03])
W = np.array([0.02, -0.03, 0.06])


def test_recovers_body_velocities_from_noisy_positions():
    rng = np.random.default_rng(1)
    samples = truth(20.0, V, W)
    ekf = Ekf(SLOW)
    ekf.reset(np.concatenate([samples[0][1], matrix_to_quat(samples[0][2]), samples[0][3]]))
    est = run(samples, ekf, rng)
    late = slice(1000, None)  # the last 10 s
    v_err = np.array([e[2][:3] - V for e in est[late]])
    w_err = np.array([e[2][3:6] - W for e in est[late]])
    qd_err = np.array([e[2][6:] - s[4] for e, s in zip(est[late], samples[late], strict=True)])
    p_err = np.array([e[0] - s[1] for e, s in zip(est[late], samples[late], strict=True)])
    rms = lambda a: float(np.sqrt(np.mean(a**2)))  # noqa: E731
    # finite differences of the same 2 mm noise would give ~0.28 m/s RMS; the filter must do far better
    assert rms(v_err) < 0.01, rms(v_err)
    assert rms(w_err) < 0.01, rms(w_err)
    assert rms(qd_err) < 0.02, rms(qd_err)
    assert rms(p_err) < 0.0015, rms(p_err)  # smoothing: below the 2 mm measurement noise
    assert ekf.rejected["position"] < 0.01 * len(samples)  # a 0.999 gate rejects few good samples


def test_rejects_a_10_cm_outlier():
    rng = np.random.default_rng(2)
    samples = truth(6.0, V, W)
    ekf = Ekf(SLOW)
    ekf.reset(np.concatenate([samples[0][1], matrix_to_quat(samples[0][2]), samples[0][3]]))
    k_out = 400
    est = run(samples, ekf, rng, outliers={k_out: np.array([0.1, 0.0, 0.0])})
    assert ekf.rejected["position"] >= 1
    assert ekf.last_d2["position"] < SLOW.gate_position
    jump = np.linalg.norm(est[k_out][0] - samples[k_out][1])
    assert jump < 0.003, jump  # the estimate did not follow the outlier
    # the same run without gating is pulled by centimetres
    rng = np.random.default_rng(2)
    ekf2 = Ekf(dataclasses.replace(SLOW, gate=False))
    ekf2.reset(np.concatenate([samples[0][1], matrix_to_quat(samples[0][2]), samples[0][3]]))
    est2 = run(samples, ekf2, rng, outliers={k_out: np.array([0.1, 0.0, 0.0])})
    assert np.linalg.norm(est2[k_out][0] - samples[k_out][1]) > 3 * jump


def test_mocap_dropout_predicts_and_reacquires():
    rng = np.random.default_rng(3)
    samples = truth(8.0, V, W)
    ekf = Ekf(SLOW)
    ekf.reset(np.concatenate([samples[0][1], matrix_to_quat(samples[0][2]), samples[0][3]]))
    est = run(samples, ekf, rng, drop=[(4.0, 5.0)])
    k_end = 499  # last tick of the 1 s gap: dead reckoning on the velocity estimate
    assert np.linalg.norm(est[k_end][0] - samples[k_end][1]) < 0.03
    assert np.linalg.norm(est[-1][0] - samples[-1][1]) < 0.004
    assert ekf.rejected["position"] < 10


def test_reacquires_after_a_real_jump():
    ekf = Ekf(dataclasses.replace(SLOW, max_rejections=5))
    ekf.reset(np.concatenate([[0, 0, -1.0], [0, 0, 0, 1.0], np.zeros(8)]))
    accepted = []
    for _ in range(10):
        ekf.predict(DT)
        accepted.append(ekf.update_position(np.array([0.3, 0.0, -1.0])))
    assert accepted[:5] == [False] * 5 and accepted[5]
    assert ekf.rejected["position"] == 5


def test_latency_compensation_removes_the_lag_bias():
    rng = np.random.default_rng(4)
    samples = truth(10.0, V, np.zeros(3))
    age = 0.03  # 3 frames late
    errs = {}
    for comp in (True, False):
        ekf = Ekf(dataclasses.replace(SLOW, latency_compensation=comp))
        ekf.reset(np.concatenate([samples[0][1], [0, 0, 0, 1.0], samples[0][3]]))
        lag = int(round(age / DT))
        e = []
        for k, (_t, p, R, q, _) in enumerate(samples):
            if k > 0:
                ekf.predict(DT)
            ekf.update_orientation(matrix_to_quat(R))
            ekf.update_joints(q)
            if k >= lag:
                ekf.update_position(samples[k - lag][1] + rng.normal(0, 0.001, 3), age=age)
            e.append(np.linalg.norm(ekf.position - p))
        errs[comp] = float(np.mean(e[500:]))
    # without compensation the estimate trails by ~|v| * age = 4.8 mm
    assert errs[False] > 0.003 and errs[True] < 0.001, errs


def test_orientation_stays_unit_and_matches():
    samples = truth(3.0, V, np.array([0.3, -0.2, 0.5]))
    ekf = Ekf(SLOW)
    ekf.reset(np.concatenate([samples[0][1], [0, 0, 0, 1.0], samples[0][3]]))
    run(samples, ekf, np.random.default_rng(5), ori_std=0.0)
    assert abs(np.linalg.norm(ekf.quaternion) - 1.0) < 1e-12
    R_err = quat_to_matrix(ekf.quaternion).T @ samples[-1][2]
    assert np.degrees(np.arccos(np.clip((np.trace(R_err) - 1) / 2, -1, 1))) < 0.1


def test_bad_input_raises():
    ekf = Ekf(SLOW)
    with pytest.raises(ValueError, match="position"):
        ekf.update_position(np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="q"):
        ekf.update_joints(np.zeros(7))
    with pytest.raises(ValueError, match="dt"):
        ekf.predict(0.0)
    with pytest.raises(ValueError, match="joint_std_rad"):
        EkfParams(joint_std_rad=-1.0)
