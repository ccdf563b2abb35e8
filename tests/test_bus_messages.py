"""bus.messages: the topic registry of the contract, headers and ticks everywhere, schema constraints."""

import re
import subprocess
import sys
from pathlib import Path

import msgspec
import pytest

from bus import messages as m

ARCH = Path(__file__).resolve().parent.parent / "docs" / "ARCHITECTURE.md"


def test_registry_matches_the_contract_table():
    rows = re.findall(r"^\| `([a-z/]+)` \| `(\w+)` \|", ARCH.read_text(), re.M)
    assert rows, "the key table of docs/ARCHITECTURE.md"
    assert {s: t for s, t in rows} == {s: tp.__name__ for s, tp in m.TOPICS.items()}


@pytest.mark.parametrize("tp", list(dict.fromkeys(m.TOPICS.values())), ids=lambda t: t.__name__)
def test_every_message_has_header_and_tick(tp):
    assert "header" in tp.__struct_fields__ and "tick" in tp.__struct_fields__
    body = m.json_schema(tp)["$defs"][tp.__name__]
    assert body["additionalProperties"] is False
    assert body["properties"]["header"] == {"$ref": "#/$defs/Header"}


def test_array_lengths_in_the_schema():
    props = m.json_schema(m.Truth)["$defs"]["Truth"]["properties"]
    lengths = {
        k: (p.get("minItems"), p.get("maxItems")) for k, p in props.items() if p.get("type") == "array"
    }
    assert lengths["position"] == (3, 3) and lengths["quaternion"] == (4, 4) and lengths["q"] == (8, 8)
    assert lengths["link_position"] == (9, 9) and props["link_position"]["items"]["maxItems"] == 3
    assert lengths["thrust"] == (None, None)  # m differs between vehicles
    tel = m.json_schema(m.ControllerTelemetry)["$defs"]["ControllerTelemetry"]["properties"]
    assert tel["sigma"]["minItems"] == tel["tau"]["maxItems"] == 14 and tel["wrench_error"]["minItems"] == 6
    cmd = m.json_schema(m.DriverCommand)["$defs"]["DriverCommand"]["properties"]["thruster_command"]
    assert cmd["items"] == {"type": "number", "minimum": -100.0, "maximum": 100.0}


def test_header_defaults_and_version():
    h = m.Header()
    assert (h.seq, h.stamp_ns, h.source, h.v) == (0, 0, "", m.SCHEMA_VERSION)
    assert m.ClockTick(tick=0, sim_ns=0).header is not m.ClockTick(tick=0, sim_ns=0).header
    with pytest.raises(TypeError):
        m.ClockTick(0, 0)  # keyword-only: a field order change cannot silently swap values


def test_type_for_and_schema_bytes():
    assert m.type_for("mocap/pose") is m.MocapPose
    with pytest.raises(ValueError, match="unknown topic 'mocap/poses'"):
        m.type_for("mocap/poses")
    assert msgspec.json.decode(m.json_schema_bytes(m.OpsEvent)) == m.json_schema(m.OpsEvent)


def test_pure_modules_do_not_import_zenoh():
    code = "import sys, bus, bus.messages, bus.codec, bus.keys, bus.clock; print('zenoh' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
