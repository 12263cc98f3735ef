"""Where each robot's proximity input comes from: ``ir``, ``tof`` or ``tracker`` (docs/lab.md, "Perception").

The controller sees 8 IR counts per robot whatever the source, judged against the simulator's
threshold, so each source is turned into the counts the simulator would give:

* ``ir``: the robot's own IR (minus its ``ir_baseline``), times ``ir_gain`` when
  ``calibrate --partner`` found the counts at which this robot sees another one at the
  simulator's detection gap (gain = simulator threshold / those counts).
* ``tof``: e-puck2's front time-of-flight distance, read from the 0xF8 packet; the two front
  sensors (ps0, ps7) read the simulator's table at that distance, the others read nothing.
* ``tracker``: the overhead tracker's poses of every robot, through the simulator's own ray
  casting and table (sim_backend.ir), noise-free, walls as the arena rectangle. A tracked pose is
  about 0.1 s old (camera latency, frame interval, tracker, bus), and that much sensorimotor
  latency costs the learners (docs/reproduction.md, "Lab dry run"), so each pose is first
  advanced by the wheel speeds this robot node commanded to that robot over its age. With the
  node's command history (``command``), every pose of the last ``SMOOTH_WINDOW_S`` is advanced
  through the commands in force since its capture and the results are averaged: the camera's
  noise (2 mm, 3 degrees a frame) shrinks by the square root of the frames without the lag a
  filter would add (docs/reproduction.md, "Perception between e-pucks").
"""
from __future__ import annotations

import math
import threading
import time
from collections import deque

import numpy as np
from numba import njit

from controller.backend import IR_MAX_RAW, N_IR
from controller.epuck import EpuckGeometry
from controller.proximity import DEFAULT_THRESHOLD
from sim_backend import ir

SOURCES = ("ir", "tof", "tracker")
NOTHING = float(ir.raw_from_distance(np.inf, 0.0))       # the table's floor: what a sensor reads with nothing near
FRONT = (0, 7)                                           # ps0 and ps7 look 17 degrees either side of the ToF axis
TOF_OUT_OF_RANGE_MM = 8000
MAX_POSE_AGE_S = 0.5        # a pose is dead-reckoned this long at most (the camera runs at 30 fps)
SMOOTH_WINDOW_S = 0.2       # poses this much older than a robot's newest are averaged in (about 6 frames)


@njit(cache=True)
def _arc(x, y, th, v, w, dt):
    """A pose moved at forward speed v (m/s) and turn rate w (rad/s) for dt s (constant speeds: an arc)."""
    turn = w * dt
    if abs(turn) < 1e-9:
        return x + v * dt * math.cos(th), y + v * dt * math.sin(th), th + turn
    return x + v / w * (math.sin(th + turn) - math.sin(th)), y - v / w * (math.cos(th + turn) - math.cos(th)), th + turn


@njit(cache=True)
def _arcs(poses, v, w, dt):
    out = np.empty_like(poses)
    for p in range(poses.shape[0]):
        out[p, 0], out[p, 1], out[p, 2] = _arc(poses[p, 0], poses[p, 1], poses[p, 2], v[p], w[p], dt[p])
    return out


@njit(cache=True)
def _reckon(times, poses, cmd_t, cmd_speeds, end, max_age, half_mps, mps_axle, out):
    """Each pose (P, 3), captured at ``times`` (P,), driven on to ``end`` through one robot's command
    history: (left, right) steps/s ``cmd_speeds`` (C, 2) in force from ``cmd_t`` (C,) on (the first also
    before it), for ``max_age`` s at most; arcs of constant speeds (results into ``out``)."""
    n_cmd = cmd_t.shape[0]
    for p in range(poses.shape[0]):
        x, y, th = poses[p, 0], poses[p, 1], poses[p, 2]
        begin = max(times[p], end - max_age)
        while True:
            k = 0                                   # the command in force at ``begin``
            while k + 1 < n_cmd and cmd_t[k + 1] <= begin:
                k += 1
            stop = min(end, cmd_t[k + 1]) if k + 1 < n_cmd else end
            step = stop - begin
            if not step > 0.0:
                break
            left, right = cmd_speeds[k, 0], cmd_speeds[k, 1]
            x, y, th = _arc(x, y, th, (left + right) * half_mps, (right - left) * mps_axle, step)
            begin = stop
        out[p, 0], out[p, 1], out[p, 2] = x, y, th


@njit(cache=True)
def _mean_pose(poses):
    """The mean of poses (P, 3); headings averaged as differences from the newest (the last), wrapped."""
    n = poses.shape[0]
    last = poses[n - 1, 2]
    x = y = turn = 0.0
    for p in range(n):
        x += poses[p, 0]
        y += poses[p, 1]
        d = poses[p, 2] - last
        turn += math.atan2(math.sin(d), math.cos(d))
    return np.array([x / n, y / n, last + turn / n])


def tof_counts(tof_mm: int) -> np.ndarray:
    """8 counts from one ToF distance: the front pair at that distance, the rest at the floor."""
    counts = np.full(N_IR, NOTHING)
    if 0 < tof_mm < TOF_OUT_OF_RANGE_MM:
        counts[list(FRONT)] = ir.raw_from_distance(tof_mm / 1000.0, 0.0)
    return counts


def partner_gain(threshold: int | None) -> float:
    """The factor that puts a robot's partner-detection counts on the simulator's threshold."""
    return 1.0 if threshold is None else DEFAULT_THRESHOLD / float(threshold)


class TrackedProximity:
    """The latest tracked pose of every robot -> the simulator's IR counts for each of them.

    ``update`` is called from a bus callback thread, ``counts`` from the robot node's reads.
    ``latencies_s``: for each computed row, the age of the robot's own pose used: ``clock()`` minus
    its capture time when ``clock`` runs on the tracker's clock (the emulated world's), else the wall
    seconds since it arrived (the bus and this node only, not the camera and the tracker).
    """

    def __init__(self, n_robots: int, arena_size, clock=None, geometry: EpuckGeometry = EpuckGeometry(),
                 keep: int = 10_000, max_age_s: float = MAX_POSE_AGE_S, smooth_window_s: float = SMOOTH_WINDOW_S):
        self.arena_size = tuple(float(v) for v in arena_size)
        self.radius = geometry.body_radius
        self._geometry = geometry
        self._clock = clock
        self._poses = np.full((n_robots, 3), np.nan)
        self._t = np.full(n_robots, -np.inf)
        self._arrived = np.full(n_robots, -np.inf)
        self._lock = threading.Lock()
        self.latencies_s: deque = deque(maxlen=keep)
        self.unknown = 0                       # rows asked for before the robot's first tracked pose
        self.stale = 0                         # rows from a pose older than max_age_s
        self.max_age_s = max_age_s
        self.smooth_window_s = smooth_window_s
        self._recent = [deque(maxlen=32) for _ in range(n_robots)]   # (capture time, pose), oldest first
        self._commands: deque = deque(maxlen=64)                     # (clock time, (n, 2) steps/s)

    def update(self, robot: int, t: float, pose) -> None:
        with self._lock:
            if t > self._t[robot]:
                self._t[robot], self._poses[robot], self._arrived[robot] = t, pose, time.monotonic()
                self._recent[robot].append((t, np.asarray(pose, dtype=np.float64)))

    def restart(self, robot: int, t: float, pose) -> None:
        """Forget the robot's tracked poses: it was moved (placed by hand, or teleported in a
        simulation) and is now at ``pose`` at time ``t``."""
        with self._lock:
            self._recent[robot].clear()
            self._t[robot] = -np.inf
        self.update(robot, t, pose)

    def command(self, speeds) -> None:
        """The wheel speeds (n, 2) steps/s just sent to the robots (needs the tracker's clock)."""
        if self._clock is not None:
            with self._lock:
                self._commands.append((self._clock(), np.array(speeds, dtype=np.float64)))

    def counts(self, robot: int, speeds=None) -> np.ndarray:
        """The robot's 8 counts; ``speeds`` (n, 2) steps/s: each robot's commanded wheel speeds, to
        advance its pose over its age (dead reckoning); None: through the ``command`` history if
        there is one (smoothed over the recent poses), else the poses as tracked."""
        return self.counts_many([robot], speeds)[0]

    def counts_many(self, robots, speeds=None) -> np.ndarray:
        """(len(robots), 8): the counts of each robot of ``robots``, as ``counts`` gives them, from one
        reckoning of every tracked pose (a robot node asks for all its robots each tick)."""
        robots = [int(r) for r in robots]
        poses, times, arrived, recent, commands = self._snapshot()
        out = np.full((len(robots), N_IR), NOTHING)
        seen = np.isfinite(poses).all(axis=1)             # a robot never tracked is no obstacle
        rows_out = [k for k, r in enumerate(robots) if seen[r]]
        wanted = [robots[k] for k in rows_out]
        self.unknown += len(robots) - len(wanted)
        if not wanted:
            return out
        now = self._clock() if self._clock is not None else None
        if speeds is None and commands:
            self._reckon_through(poses, seen, recent, commands, now)
        elif speeds is not None and now is not None:
            poses[seen] = self._advanced(poses[seen], np.asarray(speeds, dtype=np.float64)[seen],
                                         np.clip(now - times[seen], 0.0, self.max_age_s))
        for r in wanted:
            age = now - times[r] if now is not None else time.monotonic() - arrived[r]
            self.stale += int(age > self.max_age_s)   # dead-reckoned for max_age_s at most (the tracker lost it)
            self.latencies_s.append(age)
        # each wanted robot's own rays, among every other tracked robot of the arena (as many as there are)
        rows = np.flatnonzero(seen)
        casters = np.searchsorted(rows, wanted)
        d = ir.ray_distances(poses[rows][None], self.arena_size, self.radius, robots=casters)[0]
        counts = np.clip(ir.raw_from_distance(d, 0.0), 0, IR_MAX_RAW).astype(np.float64)
        out[rows_out] = counts
        return out

    def poses_now(self) -> np.ndarray:
        """(n, 3): every robot's pose as ``counts`` sees it now (through the command history, if there is one;
        NaN: never tracked)."""
        poses, _, _, recent, commands = self._snapshot()
        if commands:
            self._reckon_through(poses, np.isfinite(poses).all(axis=1), recent, commands, self._clock())
        return poses

    def _snapshot(self):
        with self._lock:
            return (self._poses.copy(), self._t.copy(), self._arrived.copy(), [list(r) for r in self._recent],
                    list(self._commands))

    def _reckon_through(self, poses, seen, recent, commands, now: float) -> None:
        """``poses`` of the ``seen`` robots replaced, in place, by their recent poses reckoned to ``now``."""
        cmd_t = np.array([c[0] for c in commands])
        cmd_speeds = np.stack([c[1] for c in commands])
        for i in np.flatnonzero(seen):
            poses[i] = self._smoothed(recent[i], cmd_t, cmd_speeds[:, i], now)

    def _smoothed(self, recent, cmd_t, cmd_speeds, now: float) -> np.ndarray:
        """The mean of the robot's poses of the last smooth_window_s, each reckoned to ``now``."""
        newest = recent[-1][0]
        window = [(t, p) for t, p in recent if t >= newest - self.smooth_window_s]
        starts = np.array([t for t, _ in window])
        reckoned = np.array([p for _, p in window], dtype=np.float64)
        g = self._geometry
        _reckon(starts, reckoned.copy(), cmd_t, np.ascontiguousarray(cmd_speeds), max(now, newest), self.max_age_s,
                *g.per_step, reckoned)
        return _mean_pose(reckoned)

    def _advanced(self, poses, speeds, dt):
        """Poses moved by (left, right) steps/s for dt seconds (constant speeds: an arc)."""
        v, w = self._geometry.body_velocity(speeds[:, 0], speeds[:, 1])
        dt = np.ascontiguousarray(np.broadcast_to(np.asarray(dt, dtype=np.float64), v.shape))
        return _arcs(np.ascontiguousarray(poses, dtype=np.float64), v, w, dt)

    def latency_summary(self) -> dict:
        if not self.latencies_s:
            return {"n": 0}
        lat = np.asarray(self.latencies_s)
        return {"n": int(lat.size), "stale": self.stale, "median_s": float(np.median(lat)), "p95_s": float(np.percentile(lat, 95)),
                "max_s": float(lat.max())}


def subscribe_tracked(session, tracked: TrackedProximity, prefixes) -> list:
    """Feed ``tracked`` from the tracker's pose topics (one per robot prefix, in robot order)."""
    from controller.bus import messages as m
    from controller.bus.topics import topic

    def on_pose(robot, sample):
        try:
            msg = m.decode(sample.payload.to_bytes(), expect=m.POSE)
        except m.MessageError:
            return
        tracked.update(robot, msg.t, msg.values)
    return [session.declare_subscriber(topic(p, "pose"), lambda s, i=i: on_pose(i, s))
            for i, p in enumerate(prefixes)]
