"""A simulated overhead camera: true poses in, marker detections out, with a camera's faults.

Each frame is captured at the simulation time it is due (``frame_rate``) from the true poses
at that moment, and delivered ``latency_s`` (plus up to ``latency_jitter_s``, so frames may
arrive out of order) later, stamped with its capture time like a real tracker. A marker in a
frame is missed with ``dropout_probability``; a seen one gets Gaussian position and heading
noise, and with ``outlier_probability`` is instead reported ``outlier_jump_m`` to twice that
away in a random direction with a random heading (a mis-detection). Headings are reported
in (-pi, pi]. One seeded generator: the same seed and calls give the same detections.
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from controller.detections import Detection


@dataclass(frozen=True)
class CameraParams:
    frame_rate: float = 30.0
    position_noise_m: float = 0.002
    heading_noise_rad: float = 0.05
    dropout_probability: float = 0.05
    latency_s: float = 0.05
    latency_jitter_s: float = 0.0
    outlier_probability: float = 0.01
    outlier_jump_m: float = 0.2

    def __post_init__(self) -> None:
        for name in ("frame_rate",):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"CameraParams.{name} must be > 0")
        for name in ("position_noise_m", "heading_noise_rad", "latency_s", "latency_jitter_s", "outlier_jump_m"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"CameraParams.{name} must be a finite number >= 0")
        for name in ("dropout_probability", "outlier_probability"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"CameraParams.{name} must be in [0, 1]")


@dataclass(frozen=True)
class Frame:
    seq: int
    t: float                 # capture time
    delivered_at: float
    detections: tuple        # Detection, ...
    truth: np.ndarray        # (n, 3) true poses at capture time (for evaluation only)
    outliers: tuple          # marker ids reported as outliers in this frame


class OverheadCamera:
    """Sees robot i as marker ``marker_ids[i]``; call ``step(now, true_poses)`` as the simulation advances."""

    def __init__(self, marker_ids, params: CameraParams = CameraParams(), seed: int = 0):
        self.marker_ids = tuple(int(m) for m in marker_ids)
        if len(set(self.marker_ids)) != len(self.marker_ids):
            raise ValueError(f"marker ids must be unique, got {self.marker_ids}")
        self.params = params
        self.rng = np.random.default_rng(seed)
        self.next_capture = -math.inf
        self.seq = 0
        self._in_flight: list = []          # heap of (delivered_at, seq, Frame)

    def capture(self, t: float, true_poses) -> Frame:
        """Take a frame now, regardless of the frame rate; it is delivered later by ``deliver``."""
        p, rng = self.params, self.rng
        truth = np.asarray(true_poses, dtype=np.float64).reshape(len(self.marker_ids), 3)
        n = len(self.marker_ids)
        seen = rng.random(n) >= p.dropout_probability
        outlier = rng.random(n) < p.outlier_probability
        noise = rng.normal(size=(n, 3)) * [p.position_noise_m, p.position_noise_m, p.heading_noise_rad]
        jump_angle, jump = rng.uniform(-math.pi, math.pi, n), rng.uniform(1.0, 2.0, n) * p.outlier_jump_m
        random_heading = rng.uniform(-math.pi, math.pi, n)
        detections, outliers = [], []
        for i in np.flatnonzero(seen):
            x, y, heading = truth[i] + noise[i]
            if outlier[i]:
                x = truth[i, 0] + jump[i] * math.cos(jump_angle[i])
                y = truth[i, 1] + jump[i] * math.sin(jump_angle[i])
                heading = random_heading[i]
                outliers.append(self.marker_ids[i])
            detections.append(Detection(self.marker_ids[i], float(x), float(y), _wrap(float(heading)), t))
        delivered_at = t + p.latency_s + (rng.uniform(0.0, p.latency_jitter_s) if p.latency_jitter_s else 0.0)
        frame = Frame(self.seq, t, delivered_at, tuple(detections), truth.copy(), tuple(outliers))
        heapq.heappush(self._in_flight, (delivered_at, self.seq, frame))
        self.seq += 1
        return frame

    def deliver(self, now: float) -> list:
        """Frames whose delivery time has come, in delivery order (not necessarily capture order)."""
        out = []
        while self._in_flight and self._in_flight[0][0] <= now:
            out.append(heapq.heappop(self._in_flight)[2])
        return out

    def step(self, now: float, true_poses) -> list:
        """Capture if a frame is due at ``now``, then return the frames delivered by ``now``."""
        if now >= self.next_capture - 1e-9:
            self.capture(now, true_poses)
            period = 1.0 / self.params.frame_rate
            self.next_capture = now + period if self.next_capture == -math.inf else max(self.next_capture + period, now)
        return self.deliver(now)


def _wrap(angle: float) -> float:
    return math.pi - (math.pi - angle) % (2.0 * math.pi)
