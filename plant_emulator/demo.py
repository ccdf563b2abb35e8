"""Offline demo: hold the Eelume 2020 in the C-shape with zero thrust for 60 s and print the drift.

    python -m plant_emulator.demo [--profile ideal|lab|both] [--duration 60] [--vehicle eelume_2020]

Zero thruster commands and zero joint inputs (torques for 2020, the C-shape itself as the reference for the
2016's position joints), stepped at the rig's 10 ms tick. The ideal profile (neutral buoyancy, CG at CB)
should not move at all; the lab profile (0.5 % heavy, CG 1 cm low) sinks and settles.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

import vehicle

from .config import PROFILES, PlantConfig
from .plant import Plant

C_SHAPE_DEG = (45.0, 0.0, 45.0, 0.0, 45.0, 0.0, 45.0, 0.0)


def run(profile: str, duration_s: float, vehicle_name: str = "eelume_2020", tick_s: float = 0.01) -> dict:
    """Simulate and return the drift figures (metres, degrees, wall seconds)."""
    desc = vehicle.by_name(vehicle_name)
    plant = Plant(desc, PlantConfig.profile(profile))
    q_c = np.radians(C_SHAPE_DEG)
    plant.reset(position=(0.0, 0.0, -1.0), q=q_c)
    start = plant.link_states()
    joint_in = q_c if desc.joint_mode == "position" else np.zeros(desc.n_joints)
    zero = np.zeros(desc.n_thrusters)
    steps = int(round(duration_s / tick_s))
    t0 = time.perf_counter()
    for _ in range(steps):
        plant.step(zero, joint_in, tick_s)
    wall = time.perf_counter() - t0
    end = plant.link_states()
    base = desc.base_link - 1
    d_base = end.position[base] - start.position[base]
    rot = start.rotation[base].T @ end.rotation[base]
    angle = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(rot) - 1) / 2))))
    return {
        "profile": profile,
        "t_s": plant.t,
        "base_drift_m": d_base,
        "max_link_drift_m": float(np.linalg.norm(end.position - start.position, axis=1).max()),
        "rotation_deg": angle,
        "joint_change_deg": float(np.degrees(np.abs(plant.state.q - q_c).max())),
        "wall_s": wall,
        "real_time_factor": plant.t / wall if wall > 0 else math.inf,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m plant_emulator.demo", description=__doc__.splitlines()[0])
    ap.add_argument("--profile", choices=(*PROFILES, "both"), default="both")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds (default 60)")
    ap.add_argument("--vehicle", default="eelume_2020", choices=sorted(vehicle.description.DESCRIPTIONS))
    args = ap.parse_args(argv)
    if not (math.isfinite(args.duration) and args.duration > 0):
        ap.error("--duration must be a positive number of seconds")
    profiles = PROFILES if args.profile == "both" else (args.profile,)
    print(f"{args.vehicle} in the C-shape {C_SHAPE_DEG} deg, zero thrust, {args.duration:g} s at 10 ms ticks")
    print(f"{'profile':8} {'base drift x, y, z [m]':>32} {'max link [m]':>13} {'rot [deg]':>10} "
          f"{'joints [deg]':>12} {'x real time':>11}")  # fmt: skip
    for name in profiles:
        r = run(name, args.duration, args.vehicle)
        dx, dy, dz = r["base_drift_m"]
        figures = (r["max_link_drift_m"], r["rotation_deg"], r["joint_change_deg"], r["real_time_factor"])
        print(
            f"{name:8} {dx:10.6f} {dy:10.6f} {dz:10.6f} "
            + "{:13.6f} {:10.4f} {:12.4f} {:11.1f}".format(*figures)
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
