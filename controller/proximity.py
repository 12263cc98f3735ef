"""Proximity detection: a rolling mean of the last readings of each IR sensor.

Thesis §4.1.1: the input node is stimulated while any of the 8 sensors
detects an object, decided on the mean of the 10 latest readings of each
sensor (smoothing momentary sensor failures). Readings are raw e-puck counts
(larger = closer), so "detected" means mean > threshold.
"""
from __future__ import annotations

import numpy as np

from .backend import N_IR

WINDOW = 10
# Raw count equivalent to the thesis's Stage threshold (see docs/task.md):
# the Webots e-puck table reads 104 at 6 cm and 67 at 7 cm and beyond.
DEFAULT_THRESHOLD = 95.0


class ProximityFilter:
    def __init__(self, n_robots: int, threshold: float = DEFAULT_THRESHOLD, window: int = WINDOW):
        if window < 1:
            raise ValueError("window must be >= 1")
        self.threshold = float(threshold)
        self.window = window
        self.history = np.zeros((n_robots, window, N_IR))
        self.count = np.zeros(n_robots, dtype=np.int64)   # readings so far (the mean uses what exists)

    def update(self, raw) -> np.ndarray:
        """Add one reading per robot ((n, 8) raw counts); return (n,) bool detected."""
        raw = np.asarray(raw, dtype=np.float64)
        slot = self.count % self.window
        self.history[np.arange(len(slot)), slot] = raw
        self.count += 1
        n = np.minimum(self.count, self.window)[:, None]
        mean = self.history.sum(axis=1) / n
        self.mean = mean
        return np.any(mean > self.threshold, axis=1)

    def reset(self, robots=None) -> None:
        robots = slice(None) if robots is None else robots
        self.history[robots] = 0.0
        self.count[robots] = 0
