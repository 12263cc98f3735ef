"""The action module (thesis Fig. 3.7): behaviours as wheel-speed commands.

Pure, batched (compiled) functions from raw IR counts (and a behaviour code per robot)
to wheel speeds, in motor steps/s:

* random walk, the resting behaviour: forward at a slow speed with a turn
  rate that changes at random every second or two;
* "dance left" / "dance right": turn around the detected object
  counter-clockwise / clockwise, keeping it on the left / right side at a set
  distance, using the IR sensors only;
* crash recovery: when contact is imminent (a front sensor very high), back off
  for a moment; it overrides everything else (thesis §4.1.2, C.1).

Geometry of the sensors (headings) and the robot's drive (wheel radius, axle)
come from ``controller.epuck``; the drive is a parameter, so the same code serves
simulated and real e-pucks.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import rng as crng
from .rng import fill_uniforms
from .epuck import AXLE_M, IR_HEADINGS_RAD, MAX_WHEEL_SPEED, WHEEL_RADIUS_M, metres_per_step
from .kernels import BEHAVIOUR_L, BEHAVIOUR_NONE, BEHAVIOUR_R

FRONT = (0, 1, 6, 7)        # the sensors whose readings trigger crash recovery (ps0, ps1, ps6, ps7)


@dataclass(frozen=True)
class ActionParams:
    wheel_radius: float = WHEEL_RADIUS_M
    axle: float = AXLE_M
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



# the robot's numbers reach the compiled functions as arguments: numba's cache would keep another
# module's globals as they were when it compiled (its documented caching limitation)
SENSOR_UNITS = np.ascontiguousarray(np.stack([np.cos(IR_HEADINGS_RAD), np.sin(IR_HEADINGS_RAD)], 1))


@njit(cache=True)
def _bearing(raw, i, floor, units):
    """Bearing (rad, CCW from forward) of the object robot i senses, and its strongest reading."""
    x = y = 0.0
    closest = raw[i, 0]
    for s in range(raw.shape[1]):
        excess = max(raw[i, s] - floor, 0.0)
        x += excess * units[s, 0]
        y += excess * units[s, 1]
        closest = max(closest, raw[i, s])
    return math.atan2(y, x), closest


def object_bearing(raw: np.ndarray, floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Per robot: bearing of the detected object and the strongest reading."""
    raw = np.ascontiguousarray(raw, dtype=np.float64)
    out = np.array([_bearing(raw, i, floor, SENSOR_UNITS) for i in range(raw.shape[0])])
    return out[:, 0], out[:, 1]


@njit(cache=True)
def _dance(raw, i, side, p, units):
    """Circle the detected object, keeping it on ``side`` (+1 left = counter-clockwise, -1 right)."""
    floor, speed, target_raw, orbit, g_bearing, g_distance, search = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    bearing, closest = _bearing(raw, i, floor, units)
    if closest <= floor * 1.2:                       # lost it: turn back towards its side
        return 0.6 * speed, side * search
    target = side * (math.pi / 2)
    error = math.atan2(math.sin(bearing - target), math.cos(bearing - target))
    too_far = math.log(target_raw) - math.log(max(closest, 1.0))
    # turning around the object: an intrinsic curvature towards its side, corrected by bearing and distance
    omega = side * (speed / orbit) + g_bearing * error + side * g_distance * too_far
    ahead = max(math.cos(bearing), 0.0) * min(max((closest - floor) / target_raw, 0.0), 1.0)
    return speed * (1.0 - 0.8 * ahead), omega     # slow down while the object is in front


@njit(cache=True)
def _command(raw, behaviour, turn, walk_left, recovery_left, rng, u, dance_p, walk_p, rec_p, drive_p, units, out):
    fill_uniforms(rng, u)           # every robot draws every tick: its stream ignores the batch
    walk_speed, turn_max, change_lo, change_hi, tick_s = walk_p[0], walk_p[1], walk_p[2], walk_p[3], walk_p[4]
    rec_raw, rec_speed, rec_ticks = rec_p[0], rec_p[1], int(rec_p[2])
    per_step, axle, max_speed = drive_p[0], drive_p[1], drive_p[2]
    for i in range(raw.shape[0]):
        if walk_left[i] <= 0.0:
            turn[i] = turn_max * (2.0 * u[i, 0] - 1.0)
            walk_left[i] = change_lo + (change_hi - change_lo) * u[i, 1]
        walk_left[i] -= tick_s
        v, omega = walk_speed, turn[i]
        if behaviour[i] != BEHAVIOUR_NONE:
            v, omega = _dance(raw, i, 1.0 if behaviour[i] == BEHAVIOUR_L else -1.0, dance_p, units)
        front = max(max(raw[i, 0], raw[i, 1]), max(raw[i, 6], raw[i, 7]))     # FRONT
        if front > rec_raw and recovery_left[i] <= 0:
            recovery_left[i] = rec_ticks
        if recovery_left[i] > 0:                     # crash recovery overrides everything
            v, omega = -rec_speed, 0.0
        recovery_left[i] = max(recovery_left[i] - 1, 0)
        half = 0.5 * omega * axle
        out[i, 0] = min(max((v - half) / per_step, -max_speed), max_speed)
        out[i, 1] = min(max((v + half) / per_step, -max_speed), max_speed)


class ActionModule:
    """Per-robot behaviour state (random walk, crash recovery) and the command function."""

    def __init__(self, n_robots: int, seeds, params: ActionParams = ActionParams()):
        p = self.p = params
        self.rng = crng.new_state(seeds)
        self.turn = np.zeros(n_robots)
        self.walk_left = np.zeros(n_robots)       # seconds until the next random turn change
        self.recovery_left = np.zeros(n_robots, dtype=np.int64)   # ticks of backing off still to do
        self._u = np.empty((n_robots, 2))
        self._out = np.empty((n_robots, 2))
        self._dance = np.array([p.ir_floor, p.dance_speed, p.dance_target_raw, p.dance_orbit_radius,
                                p.gain_bearing, p.gain_distance, p.search_turn])
        self._walk = np.array([p.walk_speed, p.walk_turn_max, *p.walk_change_s, p.tick_s])
        self._recovery = np.array([p.recovery_raw, p.recovery_speed, max(1, round(p.recovery_s / p.tick_s))])
        self._drive = np.array([metres_per_step(p.wheel_radius), p.axle, MAX_WHEEL_SPEED])

    def reseed(self, robot: int, seed: int) -> None:
        """Robot ``robot``'s random stream starts afresh from ``seed`` (a new agent on the robot)."""
        self.rng[robot] = crng.new_state([seed])[0]

    def reset(self, robots=None) -> None:
        robots = slice(None) if robots is None else robots
        self.turn[robots] = 0.0
        self.walk_left[robots] = 0.0
        self.recovery_left[robots] = 0

    def command(self, raw, behaviour) -> np.ndarray:
        """(n, 8) raw IR and (n,) behaviour codes -> (n, 2) wheel speeds (steps/s)."""
        raw = np.ascontiguousarray(raw, dtype=np.float64)
        _command(raw, np.asarray(behaviour, dtype=np.int8), self.turn, self.walk_left, self.recovery_left,
                 self.rng, self._u, self._dance, self._walk, self._recovery, self._drive, SENSOR_UNITS, self._out)
        return self._out.copy()


__all__ = ["ActionModule", "ActionParams", "BEHAVIOUR_L", "BEHAVIOUR_NONE", "BEHAVIOUR_R", "object_bearing"]
