"""bus.inputs: what on_tick sees (Inputs, Received) and what a tick puts without a bus (tick_outputs)."""

from bus.inputs import Inputs, Received, listed, tick_outputs
from bus.messages import ClockTick, OpsEvent


class Node:
    def on_tick(self, tick, t, inputs):
        return {"clock": ClockTick(tick=tick, sim_ns=0), "ops/events": OpsEvent(kind="info", text="on")}

    def after_tick(self, tick, t):
        return {"ops/events": [OpsEvent(kind="info", text="after")], "controller/telemetry": "later"}


def test_tick_outputs_puts_after_ticks_last_and_keeps_both_puts_of_a_topic():
    out = tick_outputs(Node(), 3, 0.03, None)
    assert list(out) == ["clock", "ops/events", "controller/telemetry"]
    assert [e.text for e in out["ops/events"]] == ["on", "after"]  # on_tick's first, as the runner puts them
    assert out["clock"].tick == 3


def test_tick_outputs_without_after_tick_is_on_ticks_dict():
    class Plain:
        def on_tick(self, tick, t, inputs):
            return None

    assert tick_outputs(Plain(), 0, 0.0, None) == {}
    assert listed(1) == [1] and listed((1, 2)) == [1, 2] and listed([3]) == [3]


def test_inputs_give_the_latest_message_and_its_age():
    r = Received(ClockTick(tick=1, sim_ns=0), recv_ns=5, age_ns=2_000_000)
    inp = Inputs({"clock": r}, {"clock": [r]}, None, 1)
    assert inp["clock"].tick == 1 and inp.get("mocap/pose") is None and inp["mocap/pose"] is None
    assert inp.age_s("clock") == 0.002 and inp.age_s("mocap/pose") is None
