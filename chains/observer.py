"""Reward observer ("reward server") for the L/R dancing task (thesis §3.1.4, §3.6, §4.2.1).

Two e-pucks meet; each dances Left (counter-clockwise around its partner,
partner on its left) or Right (clockwise, partner on its right). Same
direction: they circle each other, a *dance*, rewarded with DA = +1 to both.
Opposite directions: they *crash*, punished with DA = -0.5 to both. Anything
else (a pass-by, a null response) gives nothing.

The observer judges from poses alone -- (x, y, heading) per robot and the
time -- never from simulator internals, so the same code runs on simulator
truth and on overhead-camera tracks. Every rule uses a stretch of samples
(fitted rotations, displacements over a quarter of the window, contact held
for some time), never a single-tick difference, so millimetre/degree
tracking noise does not flip decisions. The rules and the reasons for every
default are in docs/task.md. Pairs are independent; all of them are judged
together with numpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from controller.epuck import BODY_RADIUS_M

OUTCOME_NONE, OUTCOME_DANCE, OUTCOME_CRASH = 0, 1, 2
LEFT, RIGHT = 1, -1        # counter-clockwise ("L") and clockwise ("R") dances


@dataclass(frozen=True)
class TaskParams:
    """Detection rules of the L/R dancing task. Distances are between robot centres (m)."""
    robot_radius: float = BODY_RADIUS_M
    meet_distance: float = 0.16       # an interaction starts when the robots come closer than this
    leave_distance: float = 0.22      # ... and ends when they are farther than this (hysteresis)
    crash_distance: float = 0.075     # bodies touching: 2 * radius + 4 mm of tracking margin
    crash_hold_s: float = 0.1         # contact must last this long (every sample below crash_distance)
    dance_window_s: float = 2.0       # the dance rules are judged over the last window of the interaction
    dance_bearing_deg: float = 60.0   # min net rotation of the line joining the robots over the window
    dance_heading_deg: float = 30.0   # min net heading change of EACH robot, in the same sense, over the window
    min_speed: float = 0.02           # each robot's mean speed over the window (m/s), so spinning on the spot is no dance
    repeat_dance_s: float | None = None  # reward a continuing dance again every this many s; None: once per interaction
    repeat_crash_s: float | None = None  # punish a contact that goes on again every this many s; None: once per crash
    # with repeat_crash_s: punish again until the robots part (the interaction ends), touching or not -- the crash
    # "lasting" while the robots, still mobile, back off (docs/model.md, "Readings of the reward delivery")
    repeat_crash_until_apart: bool = False
    da_reward: float = 1.0            # DA to both robots on a dance
    da_punish: float = -0.5           # DA to both robots on a crash

    def __post_init__(self) -> None:
        def check(ok: bool, message: str) -> None:
            if not ok:
                raise ValueError(f"TaskParams: {message}")

        for name, value in vars(self).items():
            if value is not None:
                check(isinstance(value, (int, float)) and math.isfinite(value),
                      f"{name} must be a finite number, got {value!r}")
        for name in ("robot_radius", "dance_window_s", "dance_bearing_deg", "dance_heading_deg"):
            check(getattr(self, name) > 0, f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("crash_hold_s", "min_speed"):
            check(getattr(self, name) >= 0, f"{name} must be >= 0, got {getattr(self, name)!r}")
        check(self.crash_distance >= 2 * self.robot_radius,
              f"crash_distance ({self.crash_distance}) must be >= 2 * robot_radius ({2 * self.robot_radius:g}): "
              "bodies cannot come closer than that, so contact would never be seen")
        check(self.crash_distance < self.meet_distance < self.leave_distance,
              f"need crash_distance < meet_distance < leave_distance, got "
              f"{self.crash_distance} / {self.meet_distance} / {self.leave_distance}")
        for name in ("repeat_dance_s", "repeat_crash_s"):
            check(getattr(self, name) is None or getattr(self, name) > 0,
                  f"{name} must be None or > 0, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class Outcomes:
    """What the observer decided for each pair this tick."""
    outcome: np.ndarray      # int8 (n_pairs,): OUTCOME_NONE / OUTCOME_DANCE / OUTCOME_CRASH
    direction: np.ndarray    # int8 (n_pairs,): LEFT (+1, CCW) or RIGHT (-1, CW) for a dance, else 0
    da: np.ndarray           # float (n_pairs,): DA to deliver to BOTH robots of the pair this tick
    interacting: np.ndarray  # bool (n_pairs,): the pair is inside an interaction


# --- pure geometry on poses of shape (..., 2, 3): robot 0 and 1, (x, y, heading) ----------

def wrap(angle):
    """Angles wrapped to (-pi, pi]."""
    return np.arctan2(np.sin(angle), np.cos(angle))


def centre_distance(poses) -> np.ndarray:
    """Distance between the two robot centres, shape (...)."""
    p = np.asarray(poses, dtype=float)
    return np.hypot(p[..., 1, 0] - p[..., 0, 0], p[..., 1, 1] - p[..., 0, 1])


def relative_bearing(poses) -> np.ndarray:
    """World-frame angle (rad, (-pi, pi]) of the line from robot 0 to robot 1, shape (...)."""
    p = np.asarray(poses, dtype=float)
    return np.arctan2(p[..., 1, 1] - p[..., 0, 1], p[..., 1, 0] - p[..., 0, 0])


def partner_bearing(poses) -> np.ndarray:
    """Bearing (rad, (-pi, pi]) of the partner in each robot's own frame, shape (..., 2).

    Positive: the partner is on the robot's left; negative: on its right.
    """
    p = np.asarray(poses, dtype=float)
    line = relative_bearing(p)
    return wrap(np.stack([line - p[..., 0, 2], line + np.pi - p[..., 1, 2]], axis=-1))


@njit(cache=True)
def _fit_change(t, a):
    """Least-squares net change of one angle series a (W,) at times t, after np.unwrap."""
    n = a.shape[0]
    u = np.empty(n)
    u[0] = a[0]
    correction = 0.0
    for i in range(1, n):
        dd = a[i] - a[i - 1]
        mod = (dd + math.pi) % (2 * math.pi) - math.pi
        if mod == -math.pi and dd > 0:
            mod = math.pi
        if abs(dd) >= math.pi:
            correction += mod - dd
        u[i] = a[i] + correction
    tm = t.mean()
    num = den = 0.0
    for i in range(n):
        num += u[i] * (t[i] - tm)
        den += (t[i] - tm) ** 2
    return num / den * (t[n - 1] - t[0])


def fitted_change(t, angles) -> np.ndarray:
    """Net change of angle series over their time span, from a least-squares line.

    angles: (..., W) samples at times t (W,), any wrapping (they are unwrapped
    along the last axis). Returns (...): fitted rate * (t[-1] - t[0]). Unlike
    last-minus-first it averages the noise of every sample.
    """
    t = np.ascontiguousarray(t, dtype=float)
    a = np.asarray(angles, dtype=float)
    flat = np.ascontiguousarray(a.reshape(-1, a.shape[-1]))
    return np.array([_fit_change(t, row) for row in flat]).reshape(a.shape[:-1])[()]


@njit(cache=True)
def _mean_speed(t, window, r):
    """Mean speed of robot r (m/s): displacement over quarter-window strides, so noise does not add up."""
    n = t.shape[0]
    s = max(1, (n - 1) // 4)
    acc = 0.0
    for i in range(n - s):
        dx = window[i + s, r, 0] - window[i, r, 0]
        dy = window[i + s, r, 1] - window[i, r, 1]
        acc += math.hypot(dx, dy) / (t[i + s] - t[i])
    return acc / (n - s)


@njit(cache=True)
def _dance_sense(t, w, bearing_min, heading_min, min_speed):
    """LEFT (+1) / RIGHT (-1) if the pair danced over the window w (W, 2, 3) at times t, else 0."""
    n = t.shape[0]
    line = np.empty(n)
    heading = np.empty(n)
    for i in range(n):
        line[i] = math.atan2(w[i, 1, 1] - w[i, 0, 1], w[i, 1, 0] - w[i, 0, 0])
    turned = _fit_change(t, line)
    sense = 1.0 if turned > 0 else (-1.0 if turned < 0 else 0.0)
    if not sense * turned >= bearing_min:
        return 0
    for r in range(2):
        side = 0.0
        for i in range(n):
            heading[i] = w[i, r, 2]
            side += math.sin(line[i] - w[i, r, 2] + (math.pi if r == 1 else 0.0))   # partner's side, robot r
        if not (sense * _fit_change(t, heading) >= heading_min and sense * side > 0
                and _mean_speed(t, w, r) >= min_speed):
            return 0
    return int(sense)


@njit(cache=True)
def _dance_directions(t, windows, bearing_min, heading_min, min_speed, out):
    for k in range(windows.shape[0]):
        out[k] = _dance_sense(t, windows[k], bearing_min, heading_min, min_speed)


@njit(cache=True)
def _touching(ring_dist, k, head, hold_n, crash_d):
    """Every one of the last hold_n centre distances of pair k is below crash_d."""
    size = ring_dist.shape[1]
    for j in range(hold_n):
        if not ring_dist[k, (head - j) % size] < crash_d:
            return False
    return True


@njit(cache=True)
def _judge(t, poses, head, ring_t, ring_poses, ring_dist, n_in, danced, crashed, last_dance_t, last_da_t,
           p, window_n, hold_n, tick_s, outcome, direction, da, interacting):
    """One observer update for every pair: store the newest poses at ring slot ``head``, then judge."""
    meet, leave, crash_d, window_s, repeat, da_reward, da_punish, b_min, h_min, v_min, repeat_crash = (
        p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10])
    until_apart = p[11] > 0
    size = ring_t.shape[0]
    order = np.empty(window_n, dtype=np.int64)
    for j in range(window_n):
        order[j] = (head - window_n + 1 + j) % size          # the dance window, oldest first
    t_window = ring_t[order]
    window = np.empty((window_n, 2, 3))
    for k in range(n_in.shape[0]):
        ring_poses[k, head] = poses[k]
        d = ring_dist[k, head] = math.hypot(poses[k, 1, 0] - poses[k, 0, 0], poses[k, 1, 1] - poses[k, 0, 1])
        was_in = n_in[k] > 0
        if was_in and d > leave:                              # the interaction ends
            danced[k] = crashed[k] = False
            last_dance_t[k] = last_da_t[k] = -math.inf
        now_in = (was_in and d <= leave) or (not was_in and d < meet)
        n_in[k] = min(n_in[k] + 1, size) if now_in else 0
        interacting[k] = now_in
        outcome[k], direction[k], da[k] = OUTCOME_NONE, 0, 0.0
        if not now_in:
            continue
        if crashed[k]:                                         # after a crash only the contact is judged
            if (repeat_crash > 0 and t - last_da_t[k] >= repeat_crash - tick_s / 2
                    and (until_apart or _touching(ring_dist, k, head, hold_n, crash_d))):
                outcome[k], da[k] = OUTCOME_CRASH, da_punish
                last_da_t[k] = t
            continue
        if n_in[k] >= window_n:
            for j in range(window_n):
                window[j] = ring_poses[k, order[j]]
            sense = _dance_sense(t_window, window, b_min, h_min, v_min)
            if sense != 0:
                last_dance_t[k] = t
                if not danced[k] or (repeat > 0 and t - last_da_t[k] >= repeat - tick_s / 2):
                    outcome[k], direction[k], da[k] = OUTCOME_DANCE, sense, da_reward
                    danced[k] = True
                    last_da_t[k] = t
        if n_in[k] >= hold_n and t - last_dance_t[k] > window_s and _touching(ring_dist, k, head, hold_n, crash_d):
            outcome[k], da[k] = OUTCOME_CRASH, da_punish       # contact held, not while dancing
            crashed[k] = True
            last_da_t[k] = t


def dance_direction(t, window, params: TaskParams) -> np.ndarray:
    """LEFT / RIGHT if the pair danced over this window, else 0. int8 (k,).

    window: (k, W, 2, 3) chronological poses at times t (W,). A dance needs,
    all in the same rotational sense: the joining line turned at least
    dance_bearing_deg, each robot's heading turned at least dance_heading_deg,
    each robot kept the partner on that side on average; and each robot moved
    at min_speed or faster.
    """
    window = np.ascontiguousarray(window, dtype=float)
    out = np.zeros(window.shape[0], dtype=np.int8)
    _dance_directions(np.ascontiguousarray(t, dtype=float), window, math.radians(params.dance_bearing_deg),
                      math.radians(params.dance_heading_deg), params.min_speed, out)
    return out


class RewardObserver:
    """Judges n_pairs independent robot pairs, one update per tick.

    Per interaction (meet_distance in, leave_distance out): the first dance is
    rewarded, and again every repeat_dance_s while it goes on if that is set.
    Contact is a crash, punished once, unless the pair has danced within the
    last dance_window_s (a graze while circling is not a crash); after a crash
    nothing more is judged until the interaction ends. Call reset() for pairs
    whose robots are teleported (episode resets).
    """

    def __init__(self, n_pairs: int, params: TaskParams = TaskParams(), tick_s: float = 0.1):
        if isinstance(n_pairs, bool) or not isinstance(n_pairs, (int, np.integer)) or n_pairs < 1:
            raise ValueError(f"RewardObserver: n_pairs must be a positive integer, got {n_pairs!r}")
        if not isinstance(params, TaskParams):
            raise ValueError(f"RewardObserver: params must be a TaskParams, got {type(params).__name__}")
        if not (isinstance(tick_s, (int, float)) and math.isfinite(tick_s) and tick_s > 0):
            raise ValueError(f"RewardObserver: tick_s must be a positive number of seconds, got {tick_s!r}")
        if params.dance_window_s < 2 * tick_s:
            raise ValueError(f"RewardObserver: dance_window_s ({params.dance_window_s}) must span at least "
                             f"2 ticks of tick_s = {tick_s}")
        self.n_pairs, self.params, self.tick_s = int(n_pairs), params, float(tick_s)
        self.window_n = round(params.dance_window_s / tick_s) + 1     # samples spanning the dance window
        self.hold_n = round(params.crash_hold_s / tick_s) + 1         # samples spanning the contact hold
        size = max(self.window_n, self.hold_n)
        self._poses = np.zeros((self.n_pairs, size, 2, 3))            # ring buffer, newest at self._head
        self._dist = np.zeros((self.n_pairs, size))
        self._t = np.zeros(size)
        self._head = -1
        self._last_t = -math.inf
        n = self.n_pairs
        self._n_in = np.zeros(n, dtype=np.int64)           # samples of the current interaction in the ring (0: none)
        self._danced = np.zeros(n, dtype=bool)             # a dance was rewarded in this interaction
        self._crashed = np.zeros(n, dtype=bool)            # a crash was punished in this interaction
        self._last_dance_t = np.full(n, -math.inf)         # last time the dance rules held
        self._last_da_t = np.full(n, -math.inf)            # last time a dance or crash was given DA
        self._consts = np.array([params.meet_distance, params.leave_distance, params.crash_distance,
                                 params.dance_window_s, params.repeat_dance_s or -1.0, params.da_reward,
                                 params.da_punish, math.radians(params.dance_bearing_deg),
                                 math.radians(params.dance_heading_deg), params.min_speed,
                                 params.repeat_crash_s or -1.0, float(params.repeat_crash_until_apart)])

    @property
    def interacting(self) -> np.ndarray:
        return self._n_in > 0

    def reset(self, pairs=None) -> None:
        """End the interactions of `pairs` (indices or a boolean mask; None: all) and forget their poses."""
        mask = np.ones(self.n_pairs, dtype=bool) if pairs is None else np.zeros(self.n_pairs, dtype=bool)
        if pairs is not None:
            mask[np.asarray(pairs)] = True
        self._n_in[mask] = 0
        self._danced[mask] = self._crashed[mask] = False
        self._last_dance_t[mask] = self._last_da_t[mask] = -math.inf

    def update(self, t: float, poses) -> Outcomes:
        """Judge every pair at time t (s) from poses (n_pairs, 2, 3): x, y (m), heading (rad, any wrapping)."""
        poses = np.ascontiguousarray(poses, dtype=float)
        if poses.shape != (self.n_pairs, 2, 3):
            raise ValueError(f"RewardObserver.update: poses must have shape (n_pairs, 2, 3) = "
                             f"({self.n_pairs}, 2, 3) for (pair, robot, x/y/heading), got {poses.shape}")
        if not np.isfinite(poses).all():
            raise ValueError("RewardObserver.update: poses contain NaN or infinity "
                             f"(pairs {np.flatnonzero(~np.isfinite(poses).all(axis=(1, 2))).tolist()})")
        if not (math.isfinite(t) and t > self._last_t):
            raise ValueError(f"RewardObserver.update: t must increase from call to call, got {t!r} "
                             f"after {self._last_t!r}")
        self._last_t = t
        self._head = (self._head + 1) % len(self._t)
        self._t[self._head] = t

        outcome = np.zeros(self.n_pairs, dtype=np.int8)
        direction = np.zeros(self.n_pairs, dtype=np.int8)
        da = np.zeros(self.n_pairs)
        now_in = np.zeros(self.n_pairs, dtype=bool)
        _judge(t, poses, self._head, self._t, self._poses, self._dist, self._n_in, self._danced, self._crashed,
               self._last_dance_t, self._last_da_t, self._consts, self.window_n, self.hold_n, self.tick_s,
               outcome, direction, da, now_in)
        return Outcomes(outcome, direction, da, now_in)
