"""Access control and authentication (bus.access, bus.router): the credentials files, the rules, and real
Zenoh sessions on loopback against a real ``python -m bus.router`` and a real ``python -m thruster_driver``:
a session without credentials, or with a wrong password, is refused (and the router logs it); a session
with the mocap bridge's credentials cannot put a driver command, cannot arm or stop the driver, cannot fake
a liveliness token, while its own keys pass and ops's arm (with ops's credentials) does arm the driver."""

import json
import os
import stat
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest
import zenoh

from bus import access, keys
from bus.lifecycle import Control, Liveliness, Outlet, PassiveSubscriber
from bus.messages import Desired, DriverCommand, MocapPose, OpsEvent
from bus.session import access_configs, env_for, open_session

pytestmark = pytest.mark.slow
NAME = "thruster_driver"
PERIOD_NS = 10_000_000


def wait_for_line(path, text, proc, timeout_s=20.0):
    """Wait until the log file `path` contains `text` (AssertionError with the log otherwise)."""
    end = time.monotonic() + timeout_s
    while text not in path.read_text(errors="replace"):
        assert time.monotonic() < end and proc.poll() is None, f"no {text!r} in {path}:\n{path.read_text()}"
        time.sleep(0.02)


def test_credentials_are_private_and_new_per_run(tmp_path):
    d = access.write_credentials(tmp_path / "a")
    assert stat.S_IMODE(d.stat().st_mode) == 0o700
    files = sorted(p.name for p in d.iterdir())
    assert files == sorted([*(f"{n}.json" for n in access.PUBLISHES), access.DICTIONARY])
    assert all(stat.S_IMODE(p.stat().st_mode) == 0o600 for p in d.iterdir())
    c = access.Credentials.load(d / "controller.json")
    assert c.user == "controller" and len(c.password) >= 32
    assert f"controller:{c.password}\n" in (d / access.DICTIONARY).read_text()
    other = access.write_credentials(tmp_path / "b")
    assert access.Credentials.load(other / "controller.json").password != c.password


def test_credentials_files_with_a_fault_are_refused_by_name(tmp_path):
    p = tmp_path / "c.json"
    p.write_text(json.dumps({"user": "controller", "password": "x" * 32}))
    os.chmod(p, 0o644)
    with pytest.raises(access.CredentialsError, match=r"c\.json: mode 0644 lets others read it"):
        access.Credentials.load(p)
    os.chmod(p, 0o600)
    assert access.Credentials.load(p).user == "controller"
    p.write_text('{"user": "controller"}')
    with pytest.raises(access.CredentialsError, match="c.json: expected"):
        access.Credentials.load(p)
    with pytest.raises(access.CredentialsError, match="missing.json: cannot read"):
        access.Credentials.load(tmp_path / "missing.json")
    with pytest.raises(ValueError, match="no access rules for process name 'intruder'"):
        access.write_credentials(tmp_path / "d", ["intruder"])


def test_rules_deny_by_default_and_give_each_name_its_own_keys():
    rules = access.acl("r1")
    assert rules["enabled"] and rules["default_permission"] == "deny"
    by_id = {r["id"]: r for r in rules["rules"]}
    assert by_id["put-thruster_driver"]["key_exprs"] == ["aiauv/r1/driver/command", "aiauv/r1/ops/events"]
    assert by_id["put-ops"]["key_exprs"] == ["aiauv/r1/ops/control", "aiauv/r1/ops/events"]
    assert by_id["token-controller"]["key_exprs"] == ["aiauv/r1/alive/controller"]
    assert "put-recorder" not in by_id and "put-monitor" not in by_id and "token-ops" not in by_id
    assert all(r["flows"] == ["ingress"] for i, r in by_id.items() if i != "egress")
    puts = [
        k
        for r in rules["rules"]
        if "put" in r["messages"] and r["flows"] == ["ingress"]
        for k in r["key_exprs"]
    ]
    assert puts.count("aiauv/r1/driver/command") == 1 and puts.count("aiauv/r1/ops/control") == 1


def _scenario(tmp_path, duration_s=0.4):
    sc = {
        "scenario": {"name": "t", "mode": "lockstep", "duration_s": duration_s, "seed": 1},
        "vehicle": {"model": "eelume_2020", "base_link": 5},
        "rates": {"controller_hz": 100.0},
        "driver": {"watchdog_timeout_s": 0.05},
    }
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps(sc))
    return path


class Run:
    """A run's access directory, its real router process, and the test's sessions (each with its own
    credentials): ops (the launcher), the controller, and an observer with the recorder's (subscribe only)."""

    def __init__(self, tmp_path, log_env=None):
        self.run_id = f"acc-{uuid.uuid4().hex[:8]}"
        self.dir = tmp_path / self.run_id
        self.access = access.write_credentials(self.dir)
        router_cfg, self.client = access_configs()
        self.router_log = tmp_path / "router.log"
        self.procs = []
        with open(self.router_log, "wb") as log:
            self.router = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "bus.router",
                    "--run-id",
                    self.run_id,
                    "--access-dir",
                    str(self.access),
                    "--listen",
                    router_cfg.listen[0],
                ],
                stdout=log,
                stderr=subprocess.STDOUT,
                env={**os.environ, **(log_env or {})},
            )
        wait_for_line(self.router_log, "router listening on", self.router)
        self.ctl = Control(self.run_id, self.as_("ops"))
        self.session = open_session(self.as_("controller"))
        self.out = Outlet(self.session, self.run_id, "controller", ["controller/desired"])
        self.observer = open_session(self.as_("recorder"))
        self.sub = PassiveSubscriber(self.observer, self.run_id)
        self.alive = Liveliness(self.observer, self.run_id)

    def as_(self, name):
        from dataclasses import replace

        return replace(self.client, credentials=str(access.credentials_path(self.dir, name)))

    def spawn_driver(self, path, log):
        env = {**os.environ, **env_for(self.client, str(self.access))}
        proc = subprocess.Popen(
            [sys.executable, "-m", NAME, "--scenario", str(path), "--run-id", self.run_id],
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
        self.procs.append(proc)
        return proc

    def received(self):
        out = []
        for key, payload, _ in self.sub.drain():
            out.append((keys.split(self.run_id, key), json.loads(payload)))
        return out

    def close(self):
        for p in self.procs:
            if p.poll() is None:
                p.terminate()
            p.wait(timeout=10)
        self.alive.close()
        self.sub.close()
        self.out.close()
        self.observer.close()
        self.session.close()
        self.ctl.close()
        self.router.terminate()
        self.router.wait(timeout=10)


def test_a_session_without_credentials_or_with_a_wrong_password_is_refused_and_logged(tmp_path):
    run = Run(tmp_path)
    try:
        cfg = zenoh.Config()
        cfg.insert_json5("mode", '"client"')
        cfg.insert_json5("connect/endpoints", json.dumps(list(run.client.connect)))
        with pytest.raises(zenoh.ZError):
            zenoh.open(cfg)  # the run's endpoint, no credentials
        wait_for_line(run.router_log, "Expected extension", run.router)
        cfg.insert_json5("transport/auth/usrpwd/user", '"thruster_driver"')
        cfg.insert_json5("transport/auth/usrpwd/password", '"not-the-password"')
        with pytest.raises(zenoh.ZError):
            zenoh.open(cfg)
        wait_for_line(run.router_log, "Invalid password", run.router)
    finally:
        run.close()


def test_another_nodes_credentials_give_no_command_no_arming_no_stop_and_no_token(tmp_path):
    run = Run(tmp_path, {"AIAUV_ZENOH_LOG": "trace-acl"})
    log = open(tmp_path / "driver.log", "w+")  # noqa: SIM115 - the driver process writes it; closed below
    try:
        # the intruder has the mocap bridge's credentials; it declares the driver's token before the driver
        intruder = open_session(run.as_("mocap_bridge"))
        fake_token = intruder.liveliness().declare_token(keys.alive_key(run.run_id, NAME))
        fake_other = intruder.liveliness().declare_token(keys.alive_key(run.run_id, "controller"))
        bad = Outlet(
            intruder, run.run_id, "ops", ["ops/control", "ops/events", "driver/command", "mocap/pose"]
        )
        time.sleep(0.5)
        assert run.alive.alive() == set()  # neither token reached the router
        proc = run.spawn_driver(_scenario(tmp_path), log)
        run.ctl.wait_for([NAME], timeout_s=30)
        assert run.alive.wait(lambda a: NAME in a, 10.0) and run.alive.alive() == {NAME}
        # before start: the intruder arms the driver (ops/control), and asks it to stop on both keys
        bad.publish("ops/control", OpsEvent(kind="arm", node=NAME), 0)
        bad.publish("ops/control", OpsEvent(kind="stop", node=""), 0)
        bad.publish("ops/events", OpsEvent(kind="stop", node=""), 0)  # allowed key, but no node obeys it
        bad.publish(
            "mocap/pose",
            MocapPose(
                tick=0,
                frame=0,
                sample_ns=0,
                valid=False,
                position=[0.0] * 3,
                quaternion=[0.0, 0.0, 0.0, 1.0],
                reason="dropout",
            ),
            0,
        )  # own key
        time.sleep(0.3)
        run.ctl.start([NAME])
        thrust = np.full(12, 30.0)
        commands = {}
        for k in range(41):
            if k == 5:
                bad.publish(
                    "driver/command",
                    DriverCommand(
                        tick=6,
                        thruster_command=[100.0] * 12,
                        joint_torque=[16.0] * 8,
                        joint_reference=[0.0] * 8,
                        armed=True,
                        watchdog=False,
                        desired_age_ns=0,
                    ),
                    0,
                )
            if k == 20:
                run.ctl.arm(NAME, tick=25)  # ops's own arm: takes effect
            run.out.publish(
                "controller/desired",
                Desired(tick=k, thrust=list(thrust), joint_torque=[0.0] * 8, joint_reference=[0.0] * 8),
                k * PERIOD_NS,
            )
            end = time.monotonic() + 10
            while k not in commands:
                assert time.monotonic() < end and proc.poll() is None, f"no driver/command {k}"
                for suffix, m in run.received():
                    if suffix == "driver/command":
                        assert m["header"]["source"] == NAME, m  # the intruder's command never arrived
                        commands[m["tick"]] = m
                    elif suffix == "mocap/pose":
                        commands.setdefault("mocap", m)
                time.sleep(0.002)
        assert proc.wait(timeout=10) == 0  # it ran to its end: the intruder's stops were not obeyed
        fake_token.undeclare()
        fake_other.undeclare()
        intruder.close()
    finally:
        run.close()
        log.close()
    assert commands["mocap"]["header"]["source"] == "ops"  # its own key passed (the header is the Outlet's)
    for k in range(25):
        assert not commands[k]["armed"] and commands[k]["thruster_command"] == [0.0] * 12, k
    for k in range(25, 41):
        assert commands[k]["armed"] and commands[k]["thruster_command"] == [50.0] * 12, k
    text = run.router_log.read_text()
    assert "is unauthorized to" in text and "driver/command" in text  # Zenoh's refusal, at trace
