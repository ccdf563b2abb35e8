"""The Qualisys measurement model: late, noisy, sometimes missing, sometimes wrong (DESIGN §6; thesis 2.3.2).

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
frames and switching one effect on or off does not change the others.
"""

from __future__ import annotations

import bisect
from collections import deque
from dataclasses import dataclass

import numpy as np

from .config import MocapConfig

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b of quaternions [x, y, z, w]."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([
        aw * bx + bw * ax + ay * bz - az * by,
        aw * by + bw * ay + az * bx - ax * bz,
        aw * bz + bw * az + ax * by - ay * bx,
        aw * bw - ax * bx - ay * by - az * bz,
    ])


def quat_exp(rotvec: np.ndarray) -> np.ndarray:
    """Unit quaternion of a rotation vector (angle · axis)."""
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.concatenate([0.5 * rotvec, [1.0]]) / np.sqrt(1.0 + 0.25 * angle * angle)
    return np.concatenate([np.sin(0.5 * angle) / angle * rotvec, [np.cos(0.5 * angle)]])


def quat_log(q: np.ndarray) -> np.ndarray:
    """Rotation vector of a unit quaternion, angle in [0, π]."""
    q = q if q[3] >= 0.0 else -q
    s = float(np.linalg.norm(q[:3]))
    if s < 1e-12:
        return 2.0 * q[:3]
    return 2.0 * np.arctan2(s, q[3]) / s * q[:3]


def quat_conj(q: np.ndarray) -> np.ndarray:
    return np.array([-q[0], -q[1], -q[2], q[3]])


def slerp(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    """Spherical linear interpolation from q0 (s = 0) to q1 (s = 1) along the shorter arc."""
    if q0 @ q1 < 0.0:
        q1 = -q1
    return quat_multiply(q0, quat_exp(s * quat_log(quat_multiply(quat_conj(q0), q1))))


@dataclass(frozen=True)
class Frame:
    """One delivered mocap frame. `position`/`quaternion` are zeros/identity when `valid` is False."""

    index: int  # frame counter from 0
    t: float  # delivery instant [s]
    sample_t: float  # exposure instant the pose belongs to [s]
    valid: bool
    position: np.ndarray
    quaternion: np.ndarray
    reason: str  # "" | "dropout" | "volume" | "surface"
    outlier: bool = False  # diagnostics only (the wire does not say)


def _vector(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != shape:
        raise ValueError(f"mocap truth {name}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"mocap truth {name}: non-finite value")
    return a


class MocapModel:
    """Seeded Qualisys emulator over a truth history (module docstring). Mutable; `reset` starts over."""

    def __init__(self, config: MocapConfig, seed: int | np.random.SeedSequence | np.random.Generator = 0):
        if not isinstance(config, MocapConfig):
            raise ValueError(f"MocapModel.config: expected a MocapConfig, got {type(config).__name__}")
        self.config = config
        self._seed = seed
        self.reset()

    def reset(self) -> None:
        seed = self._seed
        if isinstance(seed, np.random.Generator):
            streams = seed.spawn(4)
        else:
            ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
            streams = [np.random.default_rng(s) for s in ss.spawn(4)]
        self._rng_jitter, self._rng_noise, self._rng_dropout, self._rng_outlier = streams
        self._t: list[float] = []
        self._pos: deque[np.ndarray] = deque()
        self._quat: deque[np.ndarray] = deque()
        self._links: deque[np.ndarray | None] = deque()
        self._lost = False  # Gilbert–Elliott state
        self._last_frame_t = -np.inf
        self.frames = 0
        c = self.config
        self._keep_s = c.latency_s + c.jitter_s + 2.0 * c.period_s + 0.5
        lo = np.asarray(c.volume_center_m) - 0.5 * np.asarray(c.volume_size_m)
        self._box = (lo, lo + np.asarray(c.volume_size_m))
        self._sigma_theta = np.deg2rad(c.noise_orientation_deg)

    @property
    def last_truth_t(self) -> float | None:
        """Time of the newest truth sample (None before the first)."""
        return self._t[-1] if self._t else None

    # -- truth ---------------------------------------------------------------------------------------------
    def add_truth(self, t: float, position, quaternion, link_positions=None) -> None:
        """Append one truth sample (times strictly increasing; a repeated time replaces the last sample)."""
        if not np.isfinite(t):
            raise ValueError(f"mocap truth t: non-finite {t!r}")
        p = _vector("position", position, (3,))
        q = _vector("quaternion", quaternion, (4,))
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > 1e-3:
            raise ValueError(f"mocap truth quaternion: not a unit quaternion (norm {norm:.6f})")
        links = None
        if link_positions is not None:
            links = np.asarray(link_positions, dtype=float)
            if links.ndim != 2 or links.shape[1] != 3 or not np.all(np.isfinite(links)):
                raise ValueError(f"mocap truth link_positions: expected finite (n, 3), got {links.shape}")
        if self._t and t < self._t[-1]:
            raise ValueError(f"mocap truth t: {t!r} is before the last sample {self._t[-1]!r}")
        if self._t and t == self._t[-1]:
            self._t.pop()
            self._pos.pop()
            self._quat.pop()
            self._links.pop()
        self._t.append(float(t))
        self._pos.append(p)
        self._quat.append(q / norm)
        self._links.append(links)
        while len(self._t) > 2 and self._t[1] < t - self._keep_s:
            self._t.pop(0)
            self._pos.popleft()
            self._quat.popleft()
            self._links.popleft()

    def truth_at(self, e: float) -> tuple[float, np.ndarray, np.ndarray, np.ndarray | None]:
        """(instant, position, quaternion, link positions) of the truth at e, interpolated (ends held)."""
        if not self._t:
            raise ValueError("mocap: no truth sample yet (add_truth before frame)")
        ts = self._t
        if e <= ts[0]:
            return ts[0], self._pos[0].copy(), self._quat[0].copy(), self._links[0]
        if e >= ts[-1]:
            return ts[-1], self._pos[-1].copy(), self._quat[-1].copy(), self._links[-1]
        i = bisect.bisect_right(ts, e) - 1
        s = (e - ts[i]) / (ts[i + 1] - ts[i])
        pos = (1.0 - s) * self._pos[i] + s * self._pos[i + 1]
        quat = slerp(self._quat[i], self._quat[i + 1], s)
        l0, l1 = self._links[i], self._links[i + 1]
        links = None if l0 is None or l1 is None or l0.shape != l1.shape else (1.0 - s) * l0 + s * l1
        return e, pos, quat, links

    # -- frames --------------------------------------------------------------------------------------------
    def frame(self, t: float) -> Frame:
        """The frame delivered at t (one call per frame instant; see the module docstring)."""
        if not np.isfinite(t):
            raise ValueError(f"mocap frame t: non-finite {t!r}")
        if t <= self._last_frame_t:
            raise ValueError(f"mocap frame t: {t!r} is not after the previous frame {self._last_frame_t!r}")
        self._last_frame_t = float(t)
        c = self.config
        # every stream is drawn every frame, whatever happens to it
        jitter = c.jitter_s * self._rng_jitter.random()
        noise = self._rng_noise.standard_normal(6)
        u_chain = self._rng_dropout.random()
        u_outlier = self._rng_outlier.random()
        direction = self._rng_outlier.standard_normal(3)

        exposure = t - c.latency_s - jitter
        sample_t, pos, quat, links = self.truth_at(exposure)

        if self._lost:
            self._lost = not (u_chain < c.dropout_p_exit)
        else:
            self._lost = u_chain < c.dropout_p_enter

        lo, hi = self._box
        heights = links[:, 2] if links is not None else pos[2:3]
        if np.any(heights > c.surface_z_m):
            reason = "surface"
        elif np.any(pos < lo) or np.any(pos > hi):
            reason = "volume"
        elif self._lost:
            reason = "dropout"
        else:
            reason = ""

        index = self.frames
        self.frames += 1
        if reason:
            return Frame(index, float(t), float(sample_t), False, np.zeros(3), IDENTITY.copy(), reason)
        meas_pos = pos + c.noise_position_m * noise[:3]
        outlier = u_outlier < c.outlier_p
        if outlier:
            norm = float(np.linalg.norm(direction))
            unit = direction / norm if norm > 1e-12 else np.array([1.0, 0.0, 0.0])
            meas_pos = meas_pos + c.outlier_m * unit
        meas_quat = quat_multiply(quat, quat_exp(self._sigma_theta * noise[3:]))
        meas_quat /= np.linalg.norm(meas_quat)
        return Frame(index, float(t), float(sample_t), True, meas_pos, meas_quat, "", bool(outlier))
