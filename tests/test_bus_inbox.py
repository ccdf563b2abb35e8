"""bus.inbox: Zenoh FIFO channels on the node thread: a full channel back-pressures (never drops), a blocked
wait returns on an event, on wake() and at its deadline, and a wake never leaves the session."""

import threading
import time

import zenoh
from waiting import subscribed

from bus.inbox import Inbox
from bus.lifecycle import _publisher
from bus.session import launcher_configs, open_session


def test_full_fifo_applies_back_pressure_and_loses_nothing():
    hub, node = launcher_configs()
    n, body = 20000, b"x" * 1000
    with open_session(hub) as s_hub, open_session(node) as s_node:
        inbox = Inbox(s_hub, {"data": "inbox/bp/data"}, capacity=4)
        subscribed(s_node, "inbox/bp/data")
        pub = _publisher(s_node, "inbox/bp/data")
        done = {}

        def send():
            for i in range(n):
                pub.put(i.to_bytes(4, "little") + body)
            done["t"] = time.monotonic()

        t0 = time.monotonic()
        th = threading.Thread(target=send)
        th.start()
        got, pauses = [], 0
        while len(got) < n and time.monotonic() - t0 < 30:
            got += [int.from_bytes(p[:4], "little") for _, p, _ in inbox.poll()]
            if len(got) >= 2000 * (pauses + 1):  # a consumer that stops for 0.1 s every 2000 samples
                pauses += 1
                time.sleep(0.1)
        th.join(10)
        consumer_s = time.monotonic() - t0
        inbox.close()
    assert got == list(range(n))  # a 4-sample channel, 20 MB through it, none lost or reordered
    # The sender could not run ahead: it finished only once the consumer had taken most of the burst
    # (what TCP buffers between them is at most a few MB of the 20 MB).
    assert done["t"] - t0 > 0.3 * consumer_s


def test_wait_returns_on_event_on_wake_and_at_deadline_and_wakes_stay_local():
    hub, node = launcher_configs()
    with open_session(hub) as s_hub, open_session(node) as s_node:
        inbox = Inbox(s_node, {"a": "inbox/w/a"}, events=("ops/events", "inbox/w/ev"))
        remote = s_hub.declare_subscriber("inbox/w/a", zenoh.handlers.FifoChannel(16))
        subscribed(s_hub, "inbox/w/ev")
        subscribed(s_hub, "inbox/w/a")
        # an event on the callback path interrupts a wait on another channel
        threading.Timer(0.2, lambda: s_hub.put("inbox/w/ev", b"{}")).start()
        t0 = time.monotonic()
        assert inbox.wait("a", t0 + 30.0) is None
        assert 0.15 < time.monotonic() - t0 < 20.0  # the event ended it, long before its deadline
        assert [(s, p) for s, p, _ in inbox.poll()] == [("ops/events", b"{}")]
        # wake() from another thread
        threading.Timer(0.2, inbox.wake).start()
        t0 = time.monotonic()
        assert inbox.wait("a", t0 + 30.0) is None
        assert 0.15 < time.monotonic() - t0 < 20.0
        # the deadline (the watchdog wakes the blocked recv)
        t0 = time.monotonic()
        assert inbox.wait("a", t0 + 0.3) is None
        assert 0.28 < time.monotonic() - t0 < 20.0  # returned: at its deadline, or once scheduled after it
        # a real sample is returned as such
        remote_only = zenoh.Locality.REMOTE
        threading.Timer(0.1, lambda: s_hub.put("inbox/w/a", b"data", allowed_destination=remote_only)).start()
        item = inbox.wait("a", time.monotonic() + 30.0)
        assert item is not None and item[:2] == ("a", b"data")
        time.sleep(0.2)
        assert remote.try_recv() is None  # none of the wakes reached the other session
        assert inbox.poll() == []  # and the stale wakes are not samples
        remote.undeclare()
        inbox.close()


def test_passive_subscriber_get_blocks_until_a_sample_or_its_timeout():
    from bus.lifecycle import PassiveSubscriber

    hub, node = launcher_configs()
    with open_session(hub) as s_hub, open_session(node) as s_node:
        sub = PassiveSubscriber(s_hub, "pget")
        subscribed(s_node, "aiauv/pget/clock")
        t0 = time.monotonic()
        assert sub.get(0.3) is None
        assert 0.28 < time.monotonic() - t0 < 20.0
        sent = {}

        def put():
            sent["ns"] = time.monotonic_ns()
            s_node.put("aiauv/pget/clock", b"{}")

        threading.Timer(0.1, put).start()
        key, payload, recv_ns = sub.get(30.0)
        returned_ns = time.monotonic_ns()
        assert (key, payload) == ("aiauv/pget/clock", b"{}")
        assert sent["ns"] <= recv_ns <= returned_ns  # stamped when it came, between the put and the return
        assert sub.get(0.0) is None and sub.drain() == []  # the timeout's wake is not a sample
        sub.close()
