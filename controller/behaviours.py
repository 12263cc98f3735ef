"""The action module (thesis Fig. 3.7): behaviours as wheel-speed commands.

Pure, batched functions from raw IR counts (and a behaviour code per robot)
to wheel speeds, in motor steps/s:

* random walk, the resting behaviour: forward at a slow speed with a turn
  rate that changes at random every second or two;
* "dance left" / "dance right": turn around the detected object
  counter-clockwise / clockwise, keeping it on the left / right side at a set
  distance, using the IR sensors only;
* crash recovery: when contact is imminent (a front sensor very high), back off
  for a moment; it overrides everything else (thesis §4.1.2, C.1).

Geometry of the sensors (headings) and the robot's drive (wheel radius, axle)
are parameters, so the same code serves simulated and real e-pucks.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import rng as crng
from .kernels import BEHAVIOUR_L, BEHAVIOUR_NONE, BEHAVIOUR_R

# IR sensor headings, robot frame, CCW from forward (e-puck ps0..ps7; Webots proto).
SENSOR_HEADINGS = np.radians([-17.2, -45.9, -90.0, -151.5, 151.2, 90.0, 45.8, 17.1])
FRONT = np.array([0, 1, 6, 7])


@dataclass(frozen=True)
class ActionParams:
    wheel_radius: float = 0.0205     # m
    axle: float = 0.053              # m
    ir_floor: float = 67.0           # raw count with nothing in range
    walk_speed: float = 0.035        # m/s
    walk_turn_max: float = 0.3       # rad/s, random-walk turn rate bound
    walk_change_s: tuple = (1.0, 2.0)
    dance_speed: float = 0.05        # m/s
    dance_target_raw: float = 300.0  # keep the partner at this reading (about 2.5 cm from the sensor)
    dance_orbit_radius: float = 0.10 # m: the intrinsic curvature of "turning around" (v / r towards the side)
    gain_bearing: float = 1.6        # rad/s per rad of bearing error
    gain_distance: float = 1.5       # rad/s per unit of log-reading error
    search_turn: float = 1.2         # rad/s towards the lost object's side
    recovery_raw: float = 1200.0     # a front reading above this: contact imminent (~1 cm; head-on contact reads ~1700)
    recovery_speed: float = 0.05     # m/s backwards
    recovery_s: float = 0.8
    tick_s: float = 0.1

    def wheel_speeds(self, v, omega) -> np.ndarray:
        per_step = 2.0 * math.pi * self.wheel_radius / 1000.0
        half = 0.5 * omega * self.axle
        return np.clip(np.stack([(v - half) / per_step, (v + half) / per_step], axis=-1), -1000.0, 1000.0)


def object_bearing(raw: np.ndarray, floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Bearing (rad, CCW from forward) of the detected object and the strongest reading."""
    excess = np.maximum(raw - floor, 0.0)
    x = excess @ np.cos(SENSOR_HEADINGS)
    y = excess @ np.sin(SENSOR_HEADINGS)
    return np.arctan2(y, x), raw.max(axis=1)


def dance(raw: np.ndarray, side: np.ndarray, p: ActionParams) -> tuple[np.ndarray, np.ndarray]:
    """Circle the detected object, keeping it on ``side`` (+1 left = counter-clockwise, -1 right)."""
    bearing, closest = object_bearing(raw, p.ir_floor)
    target = side * (math.pi / 2)
    error = np.arctan2(np.sin(bearing - target), np.cos(bearing - target))
    too_far = np.log(p.dance_target_raw) - np.log(np.maximum(closest, 1.0))
    # turning around the object: an intrinsic curvature towards its side, corrected by bearing and distance
    omega = side * (p.dance_speed / p.dance_orbit_radius) + p.gain_bearing * error + side * p.gain_distance * too_far
    v = np.full(raw.shape[0], p.dance_speed)
    ahead = np.maximum(np.cos(bearing), 0.0) * np.clip((closest - p.ir_floor) / p.dance_target_raw, 0.0, 1.0)
    v = v * (1.0 - 0.8 * ahead)                   # slow down while the object is in front
    lost = closest <= p.ir_floor * 1.2
    omega = np.where(lost, side * p.search_turn, omega)
    v = np.where(lost, 0.6 * p.dance_speed, v)
    return v, omega


class ActionModule:
    """Per-robot behaviour state (random walk, crash recovery) and the command function."""

    def __init__(self, n_robots: int, seeds, params: ActionParams = ActionParams()):
        self.p = params
        self.rng = crng.new_state(seeds)
        self.turn = np.zeros(n_robots)
        self.walk_left = np.zeros(n_robots)       # seconds until the next random turn change
        self.recovery_left = np.zeros(n_robots, dtype=np.int64)   # ticks of backing off still to do
        self._u = np.empty((n_robots, 2))

    def reset(self, robots=None) -> None:
        robots = slice(None) if robots is None else robots
        self.turn[robots] = 0.0
        self.walk_left[robots] = 0.0
        self.recovery_left[robots] = 0

    def _random_walk(self) -> tuple[np.ndarray, np.ndarray]:
        p = self.p
        due = self.walk_left <= 0.0
        crng.fill_uniforms(self.rng, self._u)   # every robot draws every tick: its stream ignores the batch
        u = self._u
        self.turn = np.where(due, p.walk_turn_max * (2.0 * u[:, 0] - 1.0), self.turn)
        lo, hi = p.walk_change_s
        self.walk_left = np.where(due, lo + (hi - lo) * u[:, 1], self.walk_left)
        self.walk_left -= p.tick_s
        return np.full(self.turn.shape, p.walk_speed), self.turn.copy()

    def command(self, raw, behaviour) -> np.ndarray:
        """(n, 8) raw IR and (n,) behaviour codes -> (n, 2) wheel speeds (steps/s)."""
        p = self.p
        raw = np.asarray(raw, dtype=np.float64)
        v, omega = self._random_walk()
        dancing = behaviour != BEHAVIOUR_NONE
        if np.any(dancing):
            side = np.where(behaviour == BEHAVIOUR_L, 1.0, -1.0)
            dv, domega = dance(raw, side, p)
            v, omega = np.where(dancing, dv, v), np.where(dancing, domega, omega)
        imminent = raw[:, FRONT].max(axis=1) > p.recovery_raw
        ticks = max(1, round(p.recovery_s / p.tick_s))
        self.recovery_left = np.where(imminent & (self.recovery_left <= 0), ticks, self.recovery_left)
        backing = self.recovery_left > 0
        v = np.where(backing, -p.recovery_speed, v)
        omega = np.where(backing, 0.0, omega)
        self.recovery_left = np.maximum(self.recovery_left - 1, 0)
        return p.wheel_speeds(v, omega)


__all__ = ["ActionModule", "ActionParams", "BEHAVIOUR_L", "BEHAVIOUR_NONE", "BEHAVIOUR_R", "dance", "object_bearing"]
