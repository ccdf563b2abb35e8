"""plant_emulator.demo: the offline demo runs as a real process and reports the drift."""

import subprocess
import sys

import numpy as np

from plant_emulator.demo import run


def test_demo_process_prints_the_drift_table():
    out = subprocess.run(
        [sys.executable, "-m", "plant_emulator.demo", "--duration", "1", "--profile", "both"],
        capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    lines = out.stdout.strip().splitlines()
    assert lines[0].startswith("eelume_2020 in the C-shape")
    rows = {line.split()[0]: [float(v) for v in line.split()[1:]] for line in lines[2:]}
    assert set(rows) == {"ideal", "lab"}
    assert max(abs(v) for v in rows["ideal"][:4]) < 1e-6  # the ideal robot does not move
    assert rows["lab"][2] < -0.001  # the heavy lab robot sinks


def test_demo_run_figures():
    r = run("lab", 2.0)
    assert r["t_s"] == 2.0 or abs(r["t_s"] - 2.0) < 1e-9
    assert r["base_drift_m"][2] < 0 and np.isfinite(r["real_time_factor"])
