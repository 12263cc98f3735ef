"""Proximity detection: a rolling mean of the last readings of each IR sensor.

Thesis §4.1.1: the input node is stimulated while any of the 8 sensors
detects an object, decided on the mean of the 10 latest readings of each
sensor (smoothing momentary sensor failures). Readings are raw e-puck counts
(larger = closer), so "detected" means mean > threshold.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .backend import N_IR

WINDOW = 10
# Raw count equivalent to the thesis's Stage threshold (see docs/task.md):
# the Webots e-puck table reads 104 at 6 cm and 67 at 7 cm and beyond.
DEFAULT_THRESHOLD = 95.0


@njit(cache=True)
def _update(history, count, raw, threshold, mean, detected):
    n_robots, window, n_ir = history.shape
    for i in range(n_robots):
        slot = count[i] % window
        for s in range(n_ir):
            history[i, slot, s] = raw[i, s]
        count[i] += 1
        filled = min(count[i], window)
        detected[i] = False
        for s in range(n_ir):
            acc = 0.0
            for j in range(window):
                acc += history[i, j, s]
            mean[i, s] = acc / filled
            if mean[i, s] > threshold:
                detected[i] = True


class ProximityFilter:
    def __init__(self, n_robots: int, threshold: float = DEFAULT_THRESHOLD, window: int = WINDOW):
        if window < 1:
            raise ValueError("window must be >= 1")
        self.threshold = float(threshold)
        self.window = window
        self.history = np.zeros((n_robots, window, N_IR))
        self.count = np.zeros(n_robots, dtype=np.int64)   # readings so far (the mean uses what exists)
        self.mean = np.zeros((n_robots, N_IR))
        self._detected = np.zeros(n_robots, dtype=np.bool_)

    def update(self, raw) -> np.ndarray:
        """Add one reading per robot ((n, 8) raw counts); return (n,) bool detected."""
        raw = np.ascontiguousarray(raw, dtype=np.float64)
        _update(self.history, self.count, raw, self.threshold, self.mean, self._detected)
        return self._detected.copy()

    def reset(self, robots=None) -> None:
        robots = slice(None) if robots is None else robots
        self.history[robots] = 0.0
        self.count[robots] = 0
