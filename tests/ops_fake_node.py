"""A tiny real node for the launcher tests: joins the run's bus from the environment (as the launcher's
children do), declares its liveliness token, waits for the start event, optionally publishes the clock (and
truth/telemetry for the progress bar) at a fixed wall rate, and exits 0 at the end of the run — or misbehaves
on request (exit code, hang, stall event, ignore SIGTERM)."""

from __future__ import annotations

import argparse
import signal
import sys
import time

from bus import keys
from bus.codec import decode
from bus.lifecycle import Outlet, PassiveSubscriber
from bus.messages import ClockTick, ControllerTelemetry, OpsEvent, Truth
from bus.session import open_session, resolve


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--run-id", required=True)
    p.add_argument("--name", required=True)
    p.add_argument("--duration", type=float, default=1.0)
    p.add_argument("--period", type=float, default=0.01)
    p.add_argument("--clock", action="store_true", help="publish clock, plant/truth, controller/telemetry")
    p.add_argument("--exit-at", type=float, default=-1.0, help="sim time at which to exit with --code")
    p.add_argument("--code", type=int, default=3)
    p.add_argument("--hang-at", type=float, default=-1.0, help="sim time at which to stop publishing")
    p.add_argument("--stall-at", type=float, default=-1.0, help="sim time at which to report a stall")
    p.add_argument("--ignore-term", action="store_true")
    p.add_argument("--no-token", action="store_true")
    args, _ = p.parse_known_args()
    stop = []
    if args.ignore_term:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    else:
        signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    session = open_session(resolve())
    try:
        events = PassiveSubscriber(session, args.run_id, keys.key(args.run_id, "ops/events"))
        outlet = Outlet(
            session,
            args.run_id,
            args.name,
            ["ops/events"] + (["clock", "plant/truth", "controller/telemetry"] if args.clock else []),
        )
        token = (
            None
            if args.no_token
            else session.liveliness().declare_token(keys.alive_key(args.run_id, args.name))
        )
        print(f"{args.name}: alive", flush=True)
        started = False
        while not started and not stop:
            item = events.get(timeout_s=0.1)
            if item is not None and decode(OpsEvent, item[1], "ops/events").kind == "start":
                started = True
        t0 = time.monotonic()
        k = 0
        while not stop:
            t = k * args.period
            if t > args.duration + 1e-9:
                break
            if 0 <= args.exit_at <= t:
                print(f"{args.name}: exiting with {args.code}", flush=True)
                return args.code
            if 0 <= args.stall_at <= t:
                outlet.publish(
                    "ops/events",
                    OpsEvent(kind="stall", node=args.name, text="gate robot/sensors missing for 10 s"),
                    0,
                )
                args.stall_at = -1.0
            if args.clock and not (0 <= args.hang_at <= t):
                ns = round(t * 1e9)
                z3, q = [0.01 * t, 0.0, -1.0], [0.0, 0.0, 0.0, 1.0]
                outlet.publish(
                    "plant/truth",
                    Truth(
                        tick=k,
                        position=z3,
                        quaternion=q,
                        q=[0.0] * 8,
                        v=z3,
                        omega=z3,
                        qdot=[0.0] * 8,
                        thrust=[0.0] * 12,
                        joint_torque=[0.0] * 8,
                        link_position=[z3] * 9,
                        link_quaternion=[q] * 9,
                    ),
                    ns,
                )
                outlet.publish(
                    "controller/telemetry",
                    ControllerTelemetry(
                        tick=k,
                        law="fake",
                        observer="none",
                        sigma=[0.0] * 14,
                        k1=[],
                        k2=[],
                        position_d=[0, 0, -1.0],
                        quaternion_d=q,
                        q_d=[0.0] * 8,
                        zeta_d=[0.0] * 14,
                        position_hat=z3,
                        quaternion_hat=q,
                        q_hat=[0.0] * 8,
                        zeta_hat=[0.0] * 14,
                        tau=[0.0] * 14,
                        wrench_error=[0.0] * 6,
                    ),
                    ns,
                )
                outlet.publish("clock", ClockTick(tick=k, sim_ns=ns), ns)
            k += 1
            time.sleep(max(0.0, t0 + k * args.period - time.monotonic()))
        while args.ignore_term:
            time.sleep(0.1)
        if token is not None:
            token.undeclare()
        events.close()
        outlet.close()
    finally:
        session.close()
    print(f"{args.name}: done", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
