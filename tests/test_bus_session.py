"""bus.session: BusConfig defaults on loopback, overrides from scenario and environment, real sessions."""

import json
import time

import pytest
from waiting import subscribed, until

from bus.config import ConfigError
from bus.lifecycle import Outlet, PassiveSubscriber
from bus.messages import ClockTick
from bus.session import BusConfig, env_for, launcher_configs, open_session, resolve


def _cfg_json(cfg, key):
    return json.loads(cfg.zenoh_config().get_json(key))


def test_defaults_are_peer_loopback_no_multicast():
    cfg = BusConfig()
    assert _cfg_json(cfg, "mode") == "peer"
    assert _cfg_json(cfg, "scouting/multicast/enabled") is False
    assert _cfg_json(cfg, "listen/endpoints") == ["tcp/127.0.0.1:0"]
    assert _cfg_json(cfg, "connect/endpoints") == []
    assert _cfg_json(cfg, "transport/unicast/lowlatency") is True  # "Transport" in docs/bus.md
    assert _cfg_json(cfg, "transport/unicast/qos/enabled") is False
    assert _cfg_json(cfg, "scouting/gossip/autoconnect_strategy") == {"peer": {"to_peer": "greater-zid"}}
    assert cfg.cpu_latency_us == 0
    off = BusConfig.from_mapping({"low_latency": False})
    assert _cfg_json(off, "transport/unicast/lowlatency") is False


def test_scenario_then_environment_override():
    section = {"listen": ["tcp/127.0.0.1:7000"], "connect": ["tcp/127.0.0.1:7001"], "lockstep_timeout_s": 2}
    cfg = resolve(section, env={})
    assert cfg.listen == ("tcp/127.0.0.1:7000",) and cfg.lockstep_timeout_s == 2.0
    env = {
        "AIAUV_ZENOH_LISTEN": "tcp/0.0.0.0:7447",
        "AIAUV_ZENOH_CONNECT": "tcp/10.0.0.2:7447, tcp/10.0.0.3:7447",
    }
    cfg = resolve(section, env=env)
    assert cfg.listen == ("tcp/0.0.0.0:7447",)
    assert cfg.connect == ("tcp/10.0.0.2:7447", "tcp/10.0.0.3:7447")
    assert _cfg_json(cfg, "connect/endpoints") == ["tcp/10.0.0.2:7447", "tcp/10.0.0.3:7447"]
    assert resolve(section, env={"AIAUV_ZENOH_CONNECT": ""}).connect == ("tcp/127.0.0.1:7001",)


@pytest.mark.parametrize(
    "section, key",
    [
        ({"listn": ["tcp/127.0.0.1:0"]}, "bus.listn"),
        ({"listen": ["127.0.0.1:7447"]}, "bus.listen[0]"),
        ({"connect": ["tcp/127.0.0.1:99999"]}, "bus.connect[0]"),
        ({"mode": "router"}, "bus.mode"),
        ({"lockstep_timeout_s": -1.0}, "bus.lockstep_timeout_s"),
        ({"multicast_scouting": "no"}, "bus.multicast_scouting"),
        ({"phase_s": {"controller": -0.001}}, "bus.phase_s.controller"),
        ({"phase_s": {"controller": float("nan")}}, "bus.phase_s.controller"),
        ({"phase_s": 0.002}, "bus.phase_s"),
        ({"low_latency": "yes"}, "bus.low_latency"),
        ({"cpu_latency_us": -2}, "bus.cpu_latency_us"),
        ({"cpu_latency_us": 1.5}, "bus.cpu_latency_us"),
    ],
)
def test_bad_sections_name_the_key(section, key):
    with pytest.raises(ConfigError) as exc:
        BusConfig.from_mapping(section)
    assert exc.value.key == key


def test_phases_default_along_the_chain_and_merge_with_the_scenario():
    assert BusConfig().phase_s == {
        "plant_emulator": 0.0,
        "mocap_bridge": 0.001,
        "controller": 0.002,
        "thruster_driver": 0.004,
    }
    cfg = BusConfig.from_mapping({"phase_s": {"controller": 0.003, "monitor": 0.005}})
    assert cfg.phase_s == {
        "plant_emulator": 0.0,
        "mocap_bridge": 0.001,
        "controller": 0.003,
        "thruster_driver": 0.004,
        "monitor": 0.005,
    }
    assert BusConfig.from_mapping(json.loads(json.dumps(__import__("dataclasses").asdict(cfg)))) == cfg


def test_bad_environment_names_the_variable():
    with pytest.raises(ConfigError, match="AIAUV_ZENOH_CONNECT"):
        BusConfig().with_env({"AIAUV_ZENOH_CONNECT": "localhost"})


def test_launcher_hub_and_nodes_talk_over_explicit_endpoints():
    hub, node = launcher_configs()
    assert hub.listen[0].startswith("tcp/127.0.0.1:") and node.connect == hub.listen
    assert resolve(None, env=env_for(node)) == node
    with open_session(hub) as s_hub, open_session(node) as s_node:
        sub = PassiveSubscriber(s_hub, "sess")
        subscribed(s_node, "aiauv/sess/clock")
        out = Outlet(s_node, "sess", "t")
        out.publish("clock", ClockTick(tick=1, sim_ns=2), 3)
        got = sub.get(30.0)
        assert got is not None and got[0] == "aiauv/sess/clock"
        assert str(s_hub.zid()) in {str(z) for z in s_node.info.peers_zid()}
        out.close()
        sub.close()


def test_gossip_gives_a_direct_mesh_that_outlives_the_hub():
    """The discovery choice of docs/bus.md: nodes connect only to the launcher's listener, gossip meshes
    them, and they keep talking after the launcher's session is gone (so no traffic relays through it)."""
    hub, node = launcher_configs()
    s_hub = open_session(hub)
    nodes = [open_session(node) for _ in range(3)]
    hub_zid = s_hub.zid()
    try:
        zids = [str(s.zid()) for s in nodes]
        end = time.monotonic() + 30
        while time.monotonic() < end:
            peers = [{str(z) for z in s.info.peers_zid()} for s in nodes]
            if all(set(zids) - {z} <= p for z, p in zip(zids, peers, strict=True)):
                break
            time.sleep(0.01)
        assert all(set(zids) - {z} <= p for z, p in zip(zids, peers, strict=True)), peers
        subs = [PassiveSubscriber(s, "mesh") for s in nodes[1:]]
        subscribed(nodes[0], "aiauv/mesh/clock")  # declared to every peer directly, over the mesh's links
        s_hub.close()
        until(lambda: str(hub_zid) not in {str(z) for z in nodes[0].info.peers_zid()}, what="the hub gone")
        out = Outlet(nodes[0], "mesh", "a")
        out.publish("clock", ClockTick(tick=1, sim_ns=0), 0)
        assert all(sub.get(30.0) is not None for sub in subs)
        out.close()
    finally:
        if not s_hub.is_closed():
            s_hub.close()
        for s in nodes:
            s.close()


def test_env_overrides_of_the_scenarios_bus_are_reported():
    from bus.session import env_report

    launcher = {"AIAUV_ZENOH_ACCESS_DIR": "/r/access", "AIAUV_ZENOH_CONNECT": "tcp/127.0.0.1:7000"}
    assert env_report({}, launcher) == ""  # ops run's own endpoints over a scenario that names none
    text = env_report({"connect": ["tcp/10.0.0.2:7447"]}, launcher)
    assert (
        "AIAUV_ZENOH_CONNECT=tcp/127.0.0.1:7000 (the scenario's bus.connect: ['tcp/10.0.0.2:7447'])" in text
    )
    alone = {"AIAUV_ZENOH_CONNECT": "tcp/198.18.0.1:7447", "AIAUV_ZENOH_CREDENTIALS": "/r/access/c.json"}
    text = env_report({}, alone)
    assert (
        "AIAUV_ZENOH_CONNECT=tcp/198.18.0.1:7447" in text
        and "AIAUV_ZENOH_CREDENTIALS=/r/access/c.json" in text
    )
    assert env_report({}, {}) == ""
