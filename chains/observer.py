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
default are in docs/task.md. An arena holds R >= 2 robots; every pair (i < j) of an
arena is judged on its own, all pairs of all arenas together in one compiled loop, and each
robot's DA is the sum over the pairs it is judged in (docs/task.md, "Several robots in an arena").
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from controller.epuck import BODY_RADIUS_M
from controller.kernels import named_constants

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
    # DA latched: a judged value is delivered every tick until the pair's next judgement or the end of its
    # interaction (the observer then sends 0), as a ROS topic's last value is read every tick (docs/model.md,
    # "Readings of the reward delivery"); off: delivered once, on the tick it is judged
    da_latch: bool = False
    # a crash does not end the judging of its interaction: the robots, backing off, may meet again and dance,
    # and that dance is rewarded (its DA replacing a latched crash's); off: after a crash only the contact is
    # judged until the robots part (docs/task.md, "Decisions per interaction")
    dance_after_crash: bool = False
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


class _OnePair:
    """A per-arena field of a Judgement (2 robots per arena): the one column of its pair_ field."""

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, judged, owner=None):
        if judged is None:
            return self
        if len(judged.pairs) != 1:
            raise ValueError(f"Judgement.{self.name} is per arena, for 2 robots per arena; with "
                             f"{judged.robot_da.shape[1]} robots read pair_{self.name} (one column per pair) "
                             "or robot_da")
        return getattr(judged, f"pair_{self.name}")[:, 0]


@dataclass(frozen=True)
class Judgement:
    """What the observer decided this tick, for each pair of robots of each arena and for each robot.

    ``pairs`` lists the (i, j) robot indices (i < j) of an arena's pairs, in the order of the
    ``pair_*`` columns; it depends only on the number of robots per arena R. A robot's DA is the
    sum of the DA of the pairs it is judged in. With R = 2 there is one pair, and ``outcome``,
    ``direction``, ``da`` and ``interacting`` give it per arena, shaped (n_arenas,); with more
    robots an arena has several pairs, and those per-arena fields raise (read the pair_* fields).
    """
    pairs: tuple                  # ((i, j), ...) robot indices within an arena, i < j
    pair_outcome: np.ndarray      # int8 (n_arenas, P): OUTCOME_NONE / OUTCOME_DANCE / OUTCOME_CRASH
    pair_direction: np.ndarray    # int8 (n_arenas, P): LEFT (+1, CCW) or RIGHT (-1, CW) for a dance, else 0
    pair_da: np.ndarray           # float (n_arenas, P): DA judged for BOTH robots of the pair this tick
    pair_interacting: np.ndarray  # bool (n_arenas, P): the pair is inside an interaction
    robot_da: np.ndarray          # float (n_arenas, R): each robot's delivered DA, the sum over its pairs (with
    #                               task.da_latch a pair delivers its last judged DA until its interaction ends)

    outcome = _OnePair()         # (n_arenas,), R = 2: the arena's pair's pair_outcome ...
    direction = _OnePair()
    da = _OnePair()              # ... DA to both robots of the arena's pair
    interacting = _OnePair()


def robot_pairs(robots_per_arena: int) -> tuple:
    """Every pair (i, j), i < j, of an arena's robots, in the order the observer judges them."""
    return tuple(itertools.combinations(range(robots_per_arena), 2))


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


def observer_constants(params: TaskParams, tick_s: float) -> np.ndarray:
    """The observer kernel's constants for a task judged every tick_s seconds, each by name
    (controller.kernels.named_constants)."""
    return named_constants({
        "meet_distance": params.meet_distance, "leave_distance": params.leave_distance,
        "crash_distance": params.crash_distance, "dance_window_s": params.dance_window_s,
        "repeat_dance_s": params.repeat_dance_s or -1.0,          # <= 0: one reward per interaction
        "repeat_crash_s": params.repeat_crash_s or -1.0,          # <= 0: one punishment per interaction
        "repeat_crash_until_apart": bool(params.repeat_crash_until_apart), "da_latch": bool(params.da_latch),
        "dance_after_crash": bool(params.dance_after_crash),
        "da_reward": params.da_reward, "da_punish": params.da_punish,
        "dance_bearing_rad": math.radians(params.dance_bearing_deg),
        "dance_heading_rad": math.radians(params.dance_heading_deg), "min_speed": params.min_speed,
        "tick_s": float(tick_s),
        "window_n": round(params.dance_window_s / tick_s) + 1,   # samples spanning the dance window
        "hold_n": round(params.crash_hold_s / tick_s) + 1,       # samples spanning the contact hold
    })


@njit(cache=True)
def _touching(ring_dist, head, hold_n, crash_d):
    """Every one of the last hold_n centre distances of a pair's ring is below crash_d."""
    size = ring_dist.shape[0]
    for j in range(hold_n):
        if not ring_dist[(head - j) % size] < crash_d:
            return False
    return True


@njit(cache=True)
def _judge(t, poses, head, ring_t, ring_poses, ring_dist, pairs, n_in, danced, crashed, last_dance_t, last_da_t,
           held, consts, outcome, direction, da, interacting, robot_da):
    """One observer update for every pair of every arena: store the newest poses at ring slot ``head``,
    judge each pair, then sum each robot's delivered DA over its pairs (with da_latch the pair's ``held``
    value: its last judged DA while the interaction goes on). ``consts``: observer_constants."""
    c = consts[0]
    window_n, hold_n, crash_d = c.window_n, c.hold_n, c.crash_distance
    size = ring_t.shape[0]
    order = np.empty(window_n, dtype=np.int64)
    for j in range(window_n):
        order[j] = (head - window_n + 1 + j) % size          # the dance window, oldest first
    t_window = ring_t[order]
    window = np.empty((window_n, 2, 3))
    for k in range(poses.shape[0]):
        ring_poses[k, head] = poses[k]
        for q in range(pairs.shape[0]):
            a, b = pairs[q, 0], pairs[q, 1]
            dist = ring_dist[k, q]
            d = dist[head] = math.hypot(poses[k, b, 0] - poses[k, a, 0], poses[k, b, 1] - poses[k, a, 1])
            was_in = n_in[k, q] > 0
            if was_in and d > c.leave_distance:                # the interaction ends
                danced[k, q] = crashed[k, q] = False
                last_dance_t[k, q] = last_da_t[k, q] = -math.inf
            now_in = (was_in and d <= c.leave_distance) or (not was_in and d < c.meet_distance)
            n_in[k, q] = min(n_in[k, q] + 1, size) if now_in else 0
            interacting[k, q] = now_in
            outcome[k, q], direction[k, q], da[k, q] = OUTCOME_NONE, 0, 0.0
            if not now_in:
                continue
            if crashed[k, q]:                                  # after a crash only the contact is judged
                if (c.repeat_crash_s > 0 and t - last_da_t[k, q] >= c.repeat_crash_s - c.tick_s / 2
                        and (c.repeat_crash_until_apart or _touching(dist, head, hold_n, crash_d))):
                    outcome[k, q], da[k, q] = OUTCOME_CRASH, c.da_punish
                    last_da_t[k, q] = t
                if not c.dance_after_crash:
                    continue
            if n_in[k, q] >= window_n:
                for j in range(window_n):
                    window[j, 0] = ring_poses[k, order[j], a]
                    window[j, 1] = ring_poses[k, order[j], b]
                sense = _dance_sense(t_window, window, c.dance_bearing_rad, c.dance_heading_rad, c.min_speed)
                if sense != 0:
                    last_dance_t[k, q] = t
                    if not danced[k, q] or (c.repeat_dance_s > 0
                                            and t - last_da_t[k, q] >= c.repeat_dance_s - c.tick_s / 2):
                        outcome[k, q], direction[k, q], da[k, q] = OUTCOME_DANCE, sense, c.da_reward
                        danced[k, q] = True
                        crashed[k, q] = False                  # (dance_after_crash: the dance ends the crash)
                        last_da_t[k, q] = t
            if (not crashed[k, q] and n_in[k, q] >= hold_n and t - last_dance_t[k, q] > c.dance_window_s
                    and _touching(dist, head, hold_n, crash_d)):
                outcome[k, q], da[k, q] = OUTCOME_CRASH, c.da_punish   # contact held, not while dancing
                crashed[k, q] = True
                if c.dance_after_crash:
                    danced[k, q] = False                       # a dance after this crash is rewarded anew
                last_da_t[k, q] = t
        for r in range(robot_da.shape[1]):
            robot_da[k, r] = 0.0
        for q in range(pairs.shape[0]):
            delivered = da[k, q]
            if c.da_latch:
                if delivered == 0.0 and interacting[k, q]:
                    delivered = held[k, q]
                held[k, q] = delivered
            robot_da[k, pairs[q, 0]] += delivered
            robot_da[k, pairs[q, 1]] += delivered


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
    """Judges the robots of n_arenas independent arenas, robots_per_arena R >= 2 in each, one update per tick.

    Every pair (i < j) of an arena's robots is judged on its own, by the same rules, so several
    interactions may go on at once. Per interaction of a pair (meet_distance in, leave_distance
    out): the first dance is rewarded, and again every repeat_dance_s while it goes on if that is
    set. Contact is a crash, punished once, unless the pair has danced within the last
    dance_window_s (a graze while circling is not a crash); after a crash nothing more is judged
    for that pair until its interaction ends. With task.da_latch each pair's last judged DA is delivered
    again every tick (robot_da) until the pair's next judgement or the end of its interaction. Call reset()
    for arenas whose robots are teleported (episode resets).
    """

    def __init__(self, n_arenas: int, task: TaskParams = TaskParams(), tick_s: float = 0.1,
                 robots_per_arena: int = 2):
        for name, value, low in (("n_arenas", n_arenas, 1), ("robots_per_arena", robots_per_arena, 2)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ValueError(f"RewardObserver: {name} must be an integer >= {low}, got {value!r}")
        if not isinstance(task, TaskParams):
            raise ValueError(f"RewardObserver: task must be a TaskParams, got {type(task).__name__}")
        if not (isinstance(tick_s, (int, float)) and math.isfinite(tick_s) and tick_s > 0):
            raise ValueError(f"RewardObserver: tick_s must be a positive number of seconds, got {tick_s!r}")
        if task.dance_window_s < 2 * tick_s:
            raise ValueError(f"RewardObserver: dance_window_s ({task.dance_window_s}) must span at least "
                             f"2 ticks of tick_s = {tick_s}")
        self.n_arenas, self.robots_per_arena = int(n_arenas), int(robots_per_arena)
        self.task, self.tick_s = task, float(tick_s)
        self.pairs = robot_pairs(self.robots_per_arena)
        self._pairs = np.array(self.pairs, dtype=np.int64)
        self._consts = observer_constants(task, self.tick_s)
        size = int(max(self._consts["window_n"][0], self._consts["hold_n"][0]))
        shape = (self.n_arenas, len(self.pairs))
        self._poses = np.zeros((self.n_arenas, size, self.robots_per_arena, 3))   # ring, newest at self._head
        self._dist = np.zeros(shape + (size,))
        self._t = np.zeros(size)
        self._head = -1
        self._last_t = -math.inf
        self._n_in = np.zeros(shape, dtype=np.int64)       # samples of the current interaction in the ring (0: none)
        self._danced = np.zeros(shape, dtype=bool)         # a dance was rewarded in this interaction
        self._crashed = np.zeros(shape, dtype=bool)        # a crash was punished in this interaction
        self._last_dance_t = np.full(shape, -math.inf)     # last time the dance rules held
        self._last_da_t = np.full(shape, -math.inf)        # last time a dance or crash was given DA
        self._held = np.zeros(shape)                       # with task.da_latch: the DA each pair is delivered

    @property
    def pair_interacting(self) -> np.ndarray:
        """(n_arenas, P): which pairs are inside an interaction."""
        return self._n_in > 0

    def reset(self, arenas=None) -> None:
        """End the interactions of every pair in `arenas` (indices or a boolean mask; None: all) and forget
        their poses."""
        mask = np.ones(self.n_arenas, dtype=bool) if arenas is None else np.zeros(self.n_arenas, dtype=bool)
        if arenas is not None:
            mask[np.asarray(arenas)] = True
        self._n_in[mask] = 0
        self._danced[mask] = self._crashed[mask] = False
        self._last_dance_t[mask] = self._last_da_t[mask] = -math.inf
        self._held[mask] = 0.0

    def update(self, t: float, poses) -> Judgement:
        """Judge every pair at time t (s) from poses (n_arenas, R, 3): x, y (m), heading (rad, any wrapping)."""
        poses = np.ascontiguousarray(poses, dtype=float)
        shape = (self.n_arenas, self.robots_per_arena, 3)
        if poses.shape != shape:
            raise ValueError(f"RewardObserver.update: poses must have shape (n_arenas, robots_per_arena, 3) = "
                             f"{shape} for (arena, robot, x/y/heading), got {poses.shape}")
        if not math.isfinite(poses.sum()) and not np.isfinite(poses).all():   # one reduction when all is well
            raise ValueError("RewardObserver.update: poses contain NaN or infinity "
                             f"(arenas {np.flatnonzero(~np.isfinite(poses).all(axis=(1, 2))).tolist()})")
        if not (math.isfinite(t) and t > self._last_t):
            raise ValueError(f"RewardObserver.update: t must increase from call to call, got {t!r} "
                             f"after {self._last_t!r}")
        self._last_t = t
        self._head = (self._head + 1) % len(self._t)
        self._t[self._head] = t

        per_pair = self._n_in.shape
        outcome = np.zeros(per_pair, dtype=np.int8)
        direction = np.zeros(per_pair, dtype=np.int8)
        da = np.zeros(per_pair)
        now_in = np.zeros(per_pair, dtype=bool)
        robot_da = np.zeros((self.n_arenas, self.robots_per_arena))
        _judge(t, poses, self._head, self._t, self._poses, self._dist, self._pairs, self._n_in, self._danced,
               self._crashed, self._last_dance_t, self._last_da_t, self._held, self._consts, outcome, direction, da,
               now_in, robot_da)
        return Judgement(self.pairs, outcome, direction, da, now_in, robot_da)
