"""`ops check` checks everything a process checks at start (issue 11): it builds each rig process's node
from the resolved scenario as the process does (`ops.scenario.check_processes`), so a gain the law does not
have or a fault that cannot act is refused before anything starts, naming the key; a law override carries
the file's gains that fit the new law and names the ones it drops."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from bus.config import ConfigError
from ops import scenario as sc

ROOT = Path(__file__).resolve().parents[1]


def test_the_issues_case_a_law_override_drops_the_gains_of_the_files_law():
    s = sc.load("inspection_2020_lab", {"controller.law": "sta_adaptive"})
    assert s.configs["controller"].law == "sta_adaptive" and "k1_max" not in s.configs["controller"].gains
    assert s.notes == ("controller.gains.k1_max dropped: not a gain of sta_adaptive",)
    sc.check_processes(s)  # the controller builds with what was carried over
    kept = sc.load("inspection_2020_lab", {"controller.law": "gsta_adaptive"})
    assert "k1_max" in kept.configs["controller"].gains and not kept.notes  # same law: the gains fit


def test_a_gain_the_law_does_not_have_fails_check_as_it_would_fail_the_controller():
    s = sc.load(
        "inspection_2020_lab", {"controller.law": "sta_adaptive", "controller.gains": {"k1_max": [1.0] * 14}}
    )
    with pytest.raises(ConfigError, match=r"controller\.gains\.k1_max: not a gain of sta_adaptive"):
        sc.check_processes(s)
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "ops",
            "check",
            "inspection_2020_lab",
            "--controller",
            "sta_adaptive",
            "--set",
            "controller.gains={k1_max=[1.0]}",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert r.returncode == 2 and "controller.gains.k1_max: not a gain of sta_adaptive" in r.stderr


@pytest.mark.parametrize(
    "scenario,fault,message",
    [
        (
            "inspection_2020_short",
            {"kind": "thruster_failure", "at_s": 1.0, "index": 40},
            r"faults\.events\[0\]\.index: thruster 40 does not exist \(the vehicle has \d+ thrusters",
        ),
        (
            "inspection_2020_short",
            {"kind": "joint_failure", "at_s": 1.0, "index": 30},
            r"faults\.events\[0\]\.index: joint 30 does not exist",
        ),
        (
            "c_shape_2016",
            {"kind": "joint_failure", "at_s": 1.0, "index": 2},
            r"faults\.events\[0\]\.kind: joint_failure cannot act on position-mode joints",
        ),
    ],
)
def test_faults_that_cannot_act_are_refused_by_name(scenario, fault, message):
    s = sc.load(scenario, {"faults.events": [fault]})
    with pytest.raises(ConfigError, match=message):
        sc.check_processes(s)


def test_faults_that_can_act_pass():
    s = sc.load(
        "inspection_2020_short",
        {
            "faults.events": [
                {"kind": "thruster_failure", "at_s": 1.0, "index": 0},
                {"kind": "joint_failure", "at_s": 1.0, "index": 0},
            ]
        },
    )
    sc.check_processes(s)
