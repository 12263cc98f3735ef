"""Homing: drive e-pucks to target poses from tracked poses (docs/tracking.md, "Homing").

``go_to_pose`` is a pure closed-loop law: current pose and target in, wheel speeds (steps/s)
out. Phase "drive" steers to the target position (forward speed proportional to distance,
times cos of the bearing error so a robot facing away turns on the spot first; within
``reverse_within_m`` it may back up instead of turning round); phase "turn" rotates on the
spot to the target heading; "done" is within both tolerances and commands zero. The phase
is passed back in by the caller for hysteresis (a robot turning in place is not sent back
to "drive" unless it drifted more than ``resume_factor`` tolerances away).

``home`` runs that law for every robot of a backend until each is home, its pose is lost,
or the timeout passes; a robot that is not home gets "needs a hand" with the reason.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .epuck import AXLE_M, MAX_WHEEL_SPEED, STEPS_PER_REVOLUTION, WHEEL_RADIUS_M

DRIVE, TURN, DONE = "drive", "turn", "done"
HOME, NEEDS_A_HAND = "home", "needs a hand"


def _wrap(angle: float) -> float:
    return math.pi - (math.pi - angle) % (2.0 * math.pi)


@dataclass(frozen=True)
class HomingParams:
    wheel_radius_m: float = WHEEL_RADIUS_M
    axle_m: float = AXLE_M
    steps_per_revolution: int = STEPS_PER_REVOLUTION
    max_steps: float = MAX_WHEEL_SPEED    # the contract's clamp, steps/s (about 0.129 m/s)
    cruise_steps: float = 700.0           # straight-line speed cap, leaving headroom to steer
    position_tolerance_m: float = 0.01
    heading_tolerance_rad: float = math.radians(5.0)
    k_distance: float = 2.0               # 1/s: forward speed = k * distance (until the cruise cap)
    k_bearing: float = 3.0                # 1/s: turn rate = k * bearing error while driving
    k_heading: float = 3.0                # 1/s: turn rate = k * heading error while turning
    min_turn_rad_s: float = 0.3           # so the final turn does not creep towards the tolerance
    max_turn_rad_s: float = 2.0           # slow enough that a tracker's lag does not stop it early
    settle_s: float = 0.3                 # home() declares "home" after this long stopped within tolerance
    reverse_within_m: float = 0.05
    resume_factor: float = 2.0

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"HomingParams.{name} must be a finite number > 0, got {value!r}")
        if self.cruise_steps > self.max_steps:
            raise ValueError("HomingParams.cruise_steps must not exceed max_steps")

    @property
    def metres_per_step(self) -> float:
        return 2.0 * math.pi * self.wheel_radius_m / self.steps_per_revolution


@dataclass(frozen=True)
class HomingCommand:
    left: float            # steps/s
    right: float
    phase: str             # "drive", "turn" or "done"
    distance_m: float
    heading_error_rad: float


def wheel_speeds(v: float, omega: float, params: HomingParams = HomingParams()) -> tuple:
    """Forward speed (m/s) and turn rate (rad/s, CCW +) -> (left, right) steps/s, scaled down to max_steps."""
    half = 0.5 * omega * params.axle_m
    left, right = (v - half) / params.metres_per_step, (v + half) / params.metres_per_step
    peak = max(abs(left), abs(right))
    if peak > params.max_steps:
        left, right = left * params.max_steps / peak, right * params.max_steps / peak
    return left, right


def go_to_pose(pose, target, params: HomingParams = HomingParams(), phase: str = DRIVE) -> HomingCommand:
    """One control step from ``pose`` = (x, y, heading) towards ``target`` = (x, y, heading)."""
    x, y, heading = (float(v) for v in pose)
    tx, ty, theading = (float(v) for v in target)
    if not all(math.isfinite(v) for v in (x, y, heading, tx, ty, theading)):
        raise ValueError(f"pose and target must be finite, got {pose!r} -> {target!r}")
    if phase not in (DRIVE, TURN, DONE):
        raise ValueError(f"phase must be {DRIVE!r}, {TURN!r} or {DONE!r}, got {phase!r}")
    distance = math.hypot(tx - x, ty - y)
    heading_error = _wrap(theading - heading)
    tol = params.position_tolerance_m
    if phase == DRIVE and distance > tol or phase != DRIVE and distance > params.resume_factor * tol:
        alpha = _wrap(math.atan2(ty - y, tx - x) - heading)
        direction = 1.0
        if distance < params.reverse_within_m and abs(alpha) > 0.5 * math.pi:
            direction, alpha = -1.0, _wrap(alpha + math.pi)
        cruise = params.cruise_steps * params.metres_per_step
        v = direction * min(cruise, params.k_distance * distance) * max(0.0, math.cos(alpha))
        left, right = wheel_speeds(v, params.k_bearing * alpha, params)
        return HomingCommand(left, right, DRIVE, distance, heading_error)
    done_band = params.heading_tolerance_rad * (1.5 if phase == DONE else 1.0)
    if abs(heading_error) <= done_band:
        return HomingCommand(0.0, 0.0, DONE, distance, heading_error)
    omega = params.k_heading * heading_error
    omega = math.copysign(min(max(abs(omega), params.min_turn_rad_s), params.max_turn_rad_s), omega)
    left, right = wheel_speeds(0.0, omega, params)
    return HomingCommand(left, right, TURN, distance, heading_error)


@dataclass(frozen=True)
class HomingResult:
    status: str            # "home" or "needs a hand"
    reason: str            # "" when home; "timeout" or "pose lost"
    elapsed_s: float
    distance_m: float      # from the target at the end (nan if the pose was lost)
    heading_error_rad: float


def home(backend, get_pose, targets, timeout: float, dt: float = 0.1,
         params: HomingParams = HomingParams()) -> dict:
    """Drive every robot of ``backend`` to ``targets[i]``; robot id -> HomingResult.

    ``backend``: set_wheel_speeds((n, 2)), advance(dt), time(), robot_ids. ``get_pose(i)``:
    robot i's (x, y, heading) now, or None when its pose is lost (a lost robot is stopped
    and needs a hand at once: homing blind would drive it into a wall). Every robot is
    stopped on return. A robot is home once the law has said "done" for ``settle_s`` in a row
    (stopped, so a lagging pose estimate catches up; if it then is off, the robot moves on).
    """
    ids = tuple(backend.robot_ids)
    targets = [tuple(float(v) for v in t) for t in targets]
    if len(targets) != len(ids) or any(len(t) != 3 for t in targets):
        raise ValueError(f"need one (x, y, heading) target per robot ({len(ids)}), got {targets!r}")
    if not (math.isfinite(timeout) and timeout > 0 and math.isfinite(dt) and dt > 0):
        raise ValueError(f"timeout and dt must be > 0, got {timeout!r}, {dt!r}")
    phases = [DRIVE] * len(ids)
    done_since = [math.nan] * len(ids)
    last = [(math.nan, math.nan)] * len(ids)
    results: dict = {}
    speeds = np.zeros((len(ids), 2))
    start = backend.time()
    try:
        while True:
            elapsed = backend.time() - start
            for i in range(len(ids)):
                if i in results:
                    continue
                pose = get_pose(i)
                if pose is None:
                    results[i] = HomingResult(NEEDS_A_HAND, "pose lost", elapsed, math.nan, math.nan)
                    speeds[i] = 0.0
                    continue
                cmd = go_to_pose(pose, targets[i], params, phases[i])
                phases[i], last[i] = cmd.phase, (cmd.distance_m, cmd.heading_error_rad)
                speeds[i] = (cmd.left, cmd.right)
                if cmd.phase != DONE:
                    done_since[i] = math.nan
                elif math.isnan(done_since[i]):
                    done_since[i] = elapsed
                if elapsed - done_since[i] >= params.settle_s - 1e-9:
                    results[i] = HomingResult(HOME, "", elapsed, *last[i])
            if len(results) == len(ids):
                break
            if elapsed >= timeout:
                for i in range(len(ids)):
                    results.setdefault(i, HomingResult(NEEDS_A_HAND, "timeout", elapsed, *last[i]))
                break
            backend.set_wheel_speeds(speeds)
            backend.advance(dt)
    finally:
        backend.set_wheel_speeds(np.zeros((len(ids), 2)))
    return {ids[i]: results[i] for i in range(len(ids))}
