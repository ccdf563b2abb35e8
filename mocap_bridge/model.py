"""The Qualisys measurement model: late, noisy, sometimes missing, sometimes wrong (thesis 2.3.2).

`MocapModel(config, seed)` is fed the plant's truth (time, base-link pose, link centres) with `add_truth` and
asked with `frame(t)` for the frame delivered at each of its frame instants t:

- exposure (the frame's sample time) e = t − latency − j, j ~ U[0, jitter_s] (seeded). `MocapConfig` keeps
  jitter below one frame period, so exposures of successive frames are strictly increasing. An exposure before
  the first truth sample is held at that sample (the robot sat at its initial pose before the run), one after
  the last is held at the last (the frame cannot be newer than the truth it was built from); `sample_t` always
  says the instant the pose belongs to;
- the pose at e interpolated from the truth history: position linearly, orientation by slerp;
- Gaussian noise: position N(0, σ_p² I) [m]; orientation q_meas = q ⊗ Exp(δθ), δθ ~ N(0, σ_θ² I) [rad], a
  small rotation vector in the base body frame;
- rare outliers: the position jumps by `outlier_m` in a uniformly random direction (probability `outlier_p`);
- bursty dropouts: a two-state Gilbert–Elliott chain, good → lost with `dropout_p_enter`, lost → good with
  `dropout_p_exit` per frame, so bursts last 1/p_exit frames on average and the long-run loss rate is
  p_enter / (p_enter + p_exit);
- loss when the tracked base-link centre is outside the tracked box (`volume_*`), or when any link centre is
  above the surface (`surface_z_m`, the thesis's joints "peeking out of the water"), both at the exposure.

An invalid frame carries a reason, in priority order "surface", "volume", "dropout". Each random effect has
its own stream spawned from the seed, and every stream is drawn every frame, so the same seed gives identical
frames and switching one effect on or off does not change the others. (A stream whose effect is off, e.g.
jitter with ``jitter_s = 0``, is not drawn at all: nothing else reads it, so the frames are the same.)

Implementation (the bridge runs on the lockstep chain's critical path): the per-frame work is plain Python
floats on 3- and 4-tuples, not numpy calls on tiny arrays; the jitter, noise and dropout streams are drawn in
batches of `BATCH` frames (a batch of n draws is the same numbers as n single draws, tested). The arithmetic
is the same operation for operation as the numpy formulation it replaced, so frames are bit-identical: the
one exception is a vector norm, where numpy's dot product fuses multiply and add (different last bits for
~10 % of vectors), so `_norm3`/`_norm4` keep that dot on a preallocated buffer (one ~0.3 µs call, not the
~3 µs of `np.linalg.norm` on a fresh array), and `np.arctan2` (numpy's own, not libm's) in the slerp.
These helpers share module-level buffers: call them from one thread at a time.
"""

from __future__ import annotations

import bisect
import math
from typing import NamedTuple

import numpy as np

from vehicle.so3 import norm3 as _norm3
from vehicle.so3 import norm4 as _norm4
from vehicle.so3 import qexp as _exp
from vehicle.so3 import qmul as _mul
from vehicle.so3 import qslerp as _slerp
from vehicle.so3 import quat_conj, quat_exp, quat_log, quat_multiply, slerp  # noqa: F401 (re-exported)

from .config import MocapConfig

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
BATCH = 1024
"""Frames per batch of the jitter, noise and dropout streams."""


class Frame(NamedTuple):
    """One delivered mocap frame. `position`/`quaternion` are zeros/identity when `valid` is False. Plain
    lists of floats, owned by the frame (the bridge puts them on the wire as they are)."""

    index: int  # frame counter from 0
    t: float  # delivery instant [s]
    sample_t: float  # exposure instant the pose belongs to [s]
    valid: bool
    position: list[float]
    quaternion: list[float]
    reason: str  # "" | "dropout" | "volume" | "surface"
    outlier: bool = False  # diagnostics only (the wire does not say)


def _vector(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != shape:
        raise ValueError(f"mocap truth {name}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"mocap truth {name}: non-finite value")
    return a


def _pose(position, quaternion) -> tuple[float, ...]:
    """(px, py, pz, qx, qy, qz, qw) as floats: one sum for the common case of 7 finite numbers, the full
    check (naming the field at fault) otherwise."""
    try:
        px, py, pz = position
        qx, qy, qz, qw = quaternion
        total = px + py + pz + qx + qy + qz + qw
        if isinstance(total, float) and math.isfinite(total):
            return px, py, pz, qx, qy, qz, qw
    except (TypeError, ValueError):
        pass
    p = _vector("position", position, (3,))
    q = _vector("quaternion", quaternion, (4,))
    return (*p.tolist(), *q.tolist())


def _heights(link_positions) -> tuple[float, ...]:
    """The z of every link centre, after checking every coordinate (finite, rows of 3)."""
    try:
        total, zs = 0.0, []
        for x, y, z in link_positions:
            total += x + y + z
            zs.append(z)
        if zs and isinstance(total, float) and math.isfinite(total):
            return tuple(zs)
    except (TypeError, ValueError):
        pass
    links = np.asarray(link_positions, dtype=float)
    if links.ndim != 2 or links.shape[1] != 3 or not np.all(np.isfinite(links)):
        raise ValueError(f"mocap truth link_positions: expected finite (n, 3), got {links.shape}")
    return tuple(links[:, 2].tolist())


class MocapModel:
    """Seeded Qualisys emulator over a truth history (module docstring). Mutable; `reset` starts over."""

    def __init__(self, config: MocapConfig, seed: int | np.random.SeedSequence | np.random.Generator = 0):
        if not isinstance(config, MocapConfig):
            raise ValueError(f"MocapModel.config: expected a MocapConfig, got {type(config).__name__}")
        self.config = config
        self._seed = seed
        c = config
        # which effects can change a frame (decided once: a stream whose effect is off is not drawn)
        self._jitter_on = c.jitter_s > 0.0
        self._dropout_on = c.dropout_p_enter > 0.0  # the chain starts good and can never leave it otherwise
        self._outlier_on = c.outlier_p > 0.0
        self._keep_s = c.latency_s + c.jitter_s + 2.0 * c.period_s + 0.5
        lo = tuple(m - 0.5 * s for m, s in zip(c.volume_center_m, c.volume_size_m, strict=True))
        self._lo, self._hi = lo, tuple(a + s for a, s in zip(lo, c.volume_size_m, strict=True))
        self._sigma_theta = float(np.deg2rad(c.noise_orientation_deg))
        self.reset()

    def reset(self) -> None:
        seed = self._seed
        if isinstance(seed, np.random.Generator):
            streams = seed.spawn(4)
        else:
            ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
            streams = [np.random.default_rng(s) for s in ss.spawn(4)]
        self._rng_jitter, self._rng_noise, self._rng_dropout, self._rng_outlier = streams
        self._jitter: list[float] = []  # batches of draws and the index of the next one
        self._noise: list[float] = []
        self._chain: list[float] = []
        self._i_jitter = self._i_noise = self._i_chain = 0
        self._t: list[float] = []
        self._pose: list[tuple[float, ...]] = []  # per truth sample: (px, py, pz, qx, qy, qz, qw) unit q
        self._links: list[tuple[float, ...] | None] = []  # per truth sample: link-centre heights
        self._lost = False  # Gilbert–Elliott state
        self._last_frame_t = -math.inf
        self.frames = 0

    def prefetch(self) -> None:
        """Draw the next batch of each stream now if the current one is used up (only then: the numbers are
        the same whenever this is called); the bridge calls it off the lockstep chain's critical path."""
        if self._i_noise >= len(self._noise):
            self._noise, self._i_noise = self._rng_noise.standard_normal(6 * BATCH).tolist(), 0
        if self._jitter_on and self._i_jitter >= len(self._jitter):
            self._jitter, self._i_jitter = self._rng_jitter.random(BATCH).tolist(), 0
        if self._dropout_on and self._i_chain >= len(self._chain):
            self._chain, self._i_chain = self._rng_dropout.random(BATCH).tolist(), 0

    @property
    def last_truth_t(self) -> float | None:
        """Time of the newest truth sample (None before the first)."""
        return self._t[-1] if self._t else None

    # -- truth ---------------------------------------------------------------------------------------------
    def add_truth(self, t: float, position, quaternion, link_positions=None) -> None:
        """Append one truth sample (times strictly increasing; a repeated time replaces the last sample)."""
        if not math.isfinite(t):
            raise ValueError(f"mocap truth t: non-finite {t!r}")
        px, py, pz, qx, qy, qz, qw = _pose(position, quaternion)
        norm = _norm4(qx, qy, qz, qw)
        if abs(norm - 1.0) > 1e-3:
            raise ValueError(f"mocap truth quaternion: not a unit quaternion (norm {norm:.6f})")
        heights = None if link_positions is None else _heights(link_positions)
        ts = self._t
        if ts and t < ts[-1]:
            raise ValueError(f"mocap truth t: {t!r} is before the last sample {ts[-1]!r}")
        if ts and t == ts[-1]:
            ts.pop()
            self._pose.pop()
            self._links.pop()
        ts.append(float(t))
        self._pose.append((px, py, pz, qx / norm, qy / norm, qz / norm, qw / norm))
        self._links.append(heights)
        if len(ts) > 2 and ts[1] < t - self._keep_s:
            n = 1
            while len(ts) - n > 2 and ts[n + 1] < t - self._keep_s:
                n += 1
            del ts[:n], self._pose[:n], self._links[:n]

    def truth_at(self, e: float) -> tuple[float, tuple, tuple | None]:
        """(instant, (px, py, pz, qx, qy, qz, qw), link-centre heights or None) of the truth at e,
        interpolated (ends held)."""
        ts = self._t
        if not ts:
            raise ValueError("mocap: no truth sample yet (add_truth before frame)")
        if e <= ts[0]:
            return ts[0], self._pose[0], self._links[0]
        if e >= ts[-1]:
            return ts[-1], self._pose[-1], self._links[-1]
        i = bisect.bisect_right(ts, e) - 1
        s = (e - ts[i]) / (ts[i + 1] - ts[i])
        r = 1.0 - s
        a, b = self._pose[i], self._pose[i + 1]
        quat = _slerp(a[3:], b[3:], s)
        pose = (r * a[0] + s * b[0], r * a[1] + s * b[1], r * a[2] + s * b[2], *quat)
        l0, l1 = self._links[i], self._links[i + 1]
        links = (
            None
            if l0 is None or l1 is None or len(l0) != len(l1)
            else tuple(r * z0 + s * z1 for z0, z1 in zip(l0, l1, strict=True))
        )
        return e, pose, links

    # -- frames --------------------------------------------------------------------------------------------
    def frame(self, t: float) -> Frame:
        """The frame delivered at t (one call per frame instant; see the module docstring)."""
        if not math.isfinite(t):
            raise ValueError(f"mocap frame t: non-finite {t!r}")
        if t <= self._last_frame_t:
            raise ValueError(f"mocap frame t: {t!r} is not after the previous frame {self._last_frame_t!r}")
        t = self._last_frame_t = float(t)
        c = self.config
        # every stream whose effect is on is drawn every frame, whatever happens to it
        i = self._i_noise
        if i >= len(self._noise):  # all three batches are used up together (one draw each per frame)
            self.prefetch()
            i = 0
        n0, n1, n2, n3, n4, n5 = self._noise[i : i + 6]
        self._i_noise = i + 6
        jitter = 0.0
        if self._jitter_on:
            jitter = c.jitter_s * self._jitter[self._i_jitter]
            self._i_jitter += 1
        if self._dropout_on:
            u_chain = self._chain[self._i_chain]
            self._i_chain += 1
        outlier = False
        if self._outlier_on:
            outlier = self._rng_outlier.random() < c.outlier_p
            direction = self._rng_outlier.standard_normal(3).tolist()

        sample_t, pose, heights = self.truth_at(t - c.latency_s - jitter)
        px, py, pz, qx, qy, qz, qw = pose
        if self._dropout_on:
            if self._lost:
                self._lost = not (u_chain < c.dropout_p_exit)
            else:
                self._lost = u_chain < c.dropout_p_enter
        lo, hi = self._lo, self._hi
        if (pz > c.surface_z_m) if heights is None else (heights != () and max(heights) > c.surface_z_m):
            reason = "surface"
        elif not (lo[0] <= px <= hi[0] and lo[1] <= py <= hi[1] and lo[2] <= pz <= hi[2]):
            reason = "volume"
        elif self._lost:
            reason = "dropout"
        else:
            reason = ""

        index = self.frames
        self.frames += 1
        if reason:
            return Frame(index, t, float(sample_t), False, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], reason)
        sp = c.noise_position_m
        mx, my, mz = px + sp * n0, py + sp * n1, pz + sp * n2
        if outlier:
            norm = _norm3(*direction)
            ux, uy, uz = (d / norm for d in direction) if norm > 1e-12 else (1.0, 0.0, 0.0)
            om = c.outlier_m
            mx, my, mz = mx + om * ux, my + om * uy, mz + om * uz
        st = self._sigma_theta
        x, y, z, w = _mul(qx, qy, qz, qw, *_exp(st * n3, st * n4, st * n5))
        norm = _norm4(x, y, z, w)
        return Frame(
            index,
            t,
            float(sample_t),
            True,
            [mx, my, mz],
            [x / norm, y / norm, z / norm, w / norm],
            "",
            outlier,
        )
