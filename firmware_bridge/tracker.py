"""Tracker-agnostic pose filtering: one Kalman filter per robot over marker detections (docs/tracking.md).

Model: constant velocity on x, y and heading, state ``[x, vx, y, vy, heading, omega]``,
white-noise acceleration as process noise, the time step taken from the detection
timestamps (so frames may be missed or irregular). The heading state is kept
continuous (unwrapped): a measured heading is brought next to the prediction by wrapping
the innovation to (-pi, pi], so a robot spinning through +-pi never jumps by 2 pi. Published
headings are continuous too (``TrackedPose.heading``; ``heading_wrapped`` gives (-pi, pi]).

A detection is accepted only if its squared Mahalanobis distance to the prediction is under
the chi-square quantile ``gate_probability`` with 3 degrees of freedom; otherwise it is
rejected as an outlier and the track coasts. Detections not newer than the track's last
update are dropped (late or repeated frames). A track with no accepted detection for
``max_coast_s`` is lost; the next detection starts it again from scratch, as do
``reinit_after`` rejections in a row (a track that locked onto a bad first detection).
"""
from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass

from scipy.stats import chi2

TRACKING, COASTING, LOST = "tracking", "coasting", "lost"
ACCEPTED, STARTED, REJECTED, DROPPED_OLD, UNKNOWN_MARKER = "accepted", "started", "rejected", "dropped_old", "unknown"


def wrap(angle: float) -> float:
    """Angle in (-pi, pi]."""
    return math.pi - (math.pi - angle) % (2.0 * math.pi)


@dataclass(frozen=True)
class TrackerParams:
    position_noise_m: float = 0.002       # measurement std (camera: about 1-3 mm)
    heading_noise_rad: float = 0.05       # measurement std (about 3 degrees)
    accel_noise: float = 0.5              # m/s^2, std of the white-noise acceleration (tuned on sim manoeuvres)
    angular_accel_noise: float = 30.0     # rad/s^2 (a wheel-speed change turns the robot within a tick)
    initial_speed_std: float = 0.15       # m/s, velocity uncertainty of a new track (e-puck max 0.13 m/s)
    initial_turn_std: float = 5.0         # rad/s (e-puck spins at up to 4.9 rad/s)
    gate_probability: float = 0.999       # chi-square gate on the 3-dof innovation
    coast_after_s: float = 0.1            # status "coasting" once the last accepted detection is older
    max_coast_s: float = 0.5              # ... and "lost" once it is older than this
    reinit_after: int = 5                 # this many rejections in a row restart the track

    def __post_init__(self) -> None:
        for name in ("position_noise_m", "heading_noise_rad", "accel_noise", "angular_accel_noise",
                     "initial_speed_std", "initial_turn_std", "max_coast_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"TrackerParams.{name} must be a finite number > 0, got {value!r}")
        if not 0 < self.gate_probability < 1:
            raise ValueError(f"TrackerParams.gate_probability must be in (0, 1), got {self.gate_probability!r}")
        if not 0 <= self.coast_after_s <= self.max_coast_s:
            raise ValueError(f"TrackerParams.coast_after_s must be in [0, max_coast_s], got {self.coast_after_s!r}")
        if not (isinstance(self.reinit_after, int) and self.reinit_after >= 1):
            raise ValueError(f"TrackerParams.reinit_after must be an integer >= 1, got {self.reinit_after!r}")

    @property
    def gate(self) -> float:
        return float(chi2.ppf(self.gate_probability, df=3))


@dataclass(frozen=True)
class TrackedPose:
    robot: str
    marker_id: int
    status: str           # "tracking", "coasting" or "lost"
    t: float              # the time this estimate is for
    x: float
    y: float
    heading: float        # continuous (unwrapped), rad
    vx: float
    vy: float
    omega: float
    age_s: float          # time since the last accepted detection (inf if never seen)
    position_std_m: float

    @property
    def heading_wrapped(self) -> float:
        return wrap(self.heading)

    @property
    def pose(self) -> tuple:
        return (self.x, self.y, self.heading)


class _Axis:
    """One coordinate and its rate: a 2-state constant-velocity Kalman filter in plain floats.

    The tracker's 6-state filter is three of these: its transition, process noise (white-noise
    acceleration per coordinate), measurement matrix and measurement noise are all block-diagonal
    in (x, vx), (y, vy), (heading, omega), so its covariance stays block-diagonal and the blocks
    never interact. Written out, one frame costs microseconds instead of the milliseconds of the
    general matrix code; at 30 fps x the lab's clock scale the tracker node would otherwise fall
    behind the camera (docs/tracking.md, "Cost")."""

    __slots__ = ("x", "v", "pxx", "pxv", "pvv", "r", "q")

    def __init__(self, x: float, r: float, q: float, x_var: float, v_var: float):
        self.x, self.v = x, 0.0
        self.pxx, self.pxv, self.pvv = x_var, 0.0, v_var
        self.r, self.q = r, q                  # measurement variance; white-noise acceleration variance

    def predicted(self, dt: float) -> tuple:
        """(x, v, pxx, pxv, pvv) after ``dt`` (Q_discrete_white_noise: q [[dt^4/4, dt^3/2], [dt^3/2, dt^2]])."""
        q = self.q
        dt2 = dt * dt
        pxx = self.pxx + 2.0 * dt * self.pxv + dt2 * self.pvv + q * dt2 * dt2 / 4.0
        pxv = self.pxv + dt * self.pvv + q * dt2 * dt / 2.0
        pvv = self.pvv + q * dt2
        return self.x + dt * self.v, self.v, pxx, pxv, pvv

    def predict(self, dt: float) -> None:
        self.x, self.v, self.pxx, self.pxv, self.pvv = self.predicted(dt)

    def innovation(self, z: float) -> tuple:
        """(innovation, its variance)."""
        return z - self.x, self.pxx + self.r

    def update(self, z: float) -> None:
        y, s = self.innovation(z)
        kx, kv = self.pxx / s, self.pxv / s
        self.x += kx * y
        self.v += kv * y
        # P - K H P, symmetric: the Joseph form is not needed for a 2x2 with scalar measurement
        pxx, pxv, pvv = self.pxx, self.pxv, self.pvv
        self.pxx, self.pxv, self.pvv = pxx - kx * pxx, pxv - kx * pxv, pvv - kv * pxv


class Track:
    """The filter of one marker. ``t`` is the time of its state; ``t_seen`` of the last accepted detection."""

    def __init__(self, params: TrackerParams):
        self.params = params
        self.axes: tuple | None = None          # _Axis for x, y, heading (None before the first detection)
        self.t = -math.inf
        self.t_seen = -math.inf
        self.x_seen = None                      # (x, y, heading, vx, vy, omega) at the last accepted detection
        self.rejected_in_a_row = 0
        self.counts = dict.fromkeys((ACCEPTED, STARTED, REJECTED, DROPPED_OLD), 0)
        self._gate = params.gate

    def _start(self, t: float, z) -> None:
        p = self.params
        pos_var, head_var = p.position_noise_m ** 2, p.heading_noise_rad ** 2
        self.axes = (_Axis(float(z[0]), pos_var, p.accel_noise ** 2, pos_var, p.initial_speed_std ** 2),
                     _Axis(float(z[1]), pos_var, p.accel_noise ** 2, pos_var, p.initial_speed_std ** 2),
                     _Axis(float(z[2]), head_var, p.angular_accel_noise ** 2, head_var, p.initial_turn_std ** 2))
        self.t = self.t_seen = t
        self.x_seen = self._state()
        self.rejected_in_a_row = 0

    def _state(self) -> tuple:
        ax, ay, ah = self.axes
        return ax.x, ay.x, ah.x, ax.v, ay.v, ah.v

    def _unwrapped(self, z) -> tuple:
        """The measurement with its heading brought next to the track's (innovation wrapped to (-pi, pi])."""
        heading = self.axes[2].x
        return float(z[0]), float(z[1]), heading + wrap(float(z[2]) - heading)

    def distance2(self, z) -> float:
        """Squared Mahalanobis distance of measurement ``z`` to the current state (after predict)."""
        d2 = 0.0
        for axis, value in zip(self.axes, self._unwrapped(z)):
            y, s = axis.innovation(value)
            d2 += y * y / s
        return d2

    def offer(self, t: float, candidates) -> str:
        """Detections of this marker captured at ``t``; the closest one to the prediction is used."""
        if t <= self.t:
            self.counts[DROPPED_OLD] += len(candidates)
            return DROPPED_OLD
        if self.axes is None or t - self.t_seen > self.params.max_coast_s:
            self._start(t, candidates[0])
            self.counts[STARTED] += 1
            self.counts[DROPPED_OLD] += len(candidates) - 1
            return STARTED
        dt = t - self.t
        for axis in self.axes:
            axis.predict(dt)
        self.t = t
        d2, z = min(((self.distance2(z), z) for z in candidates), key=lambda pair: pair[0])
        if d2 > self._gate:
            self.counts[REJECTED] += len(candidates)
            self.rejected_in_a_row += 1
            if self.rejected_in_a_row >= self.params.reinit_after:
                self._start(t, z)
                self.counts[STARTED] += 1
                return STARTED
            return REJECTED
        for axis, value in zip(self.axes, self._unwrapped(z)):
            axis.update(value)
        self.t_seen = t
        self.x_seen = self._state()
        self.rejected_in_a_row = 0
        self.counts[ACCEPTED] += 1
        self.counts[REJECTED] += len(candidates) - 1
        return ACCEPTED

    def estimate(self, t: float, robot: str, marker_id: int) -> TrackedPose:
        p = self.params
        if self.axes is None:
            nan = math.nan
            return TrackedPose(robot, marker_id, LOST, t, nan, nan, nan, nan, nan, nan, math.inf, math.inf)
        age = max(0.0, t - self.t_seen)
        if age > p.max_coast_s:
            (x, y, heading, vx, vy, omega), std, status = self.x_seen, math.inf, LOST   # never extrapolate a lost robot
        else:
            dt = max(t - self.t, 0.0)
            (x, vx, pxx, _, _), (y, vy, pyy, _, _), (heading, omega, _, _, _) = (a.predicted(dt) for a in self.axes)
            std = math.sqrt(max(pxx, pyy))
            status = TRACKING if age <= p.coast_after_s else COASTING
        return TrackedPose(robot, marker_id, status, t, float(x), float(y), float(heading),
                           float(vx), float(vy), float(omega), age, std)


class PoseTracker:
    """Filters the detections of the markers in ``markers`` (marker id -> robot id)."""

    def __init__(self, markers, params: TrackerParams = TrackerParams()):
        markers = dict(markers)
        if not markers:
            raise ValueError("PoseTracker needs at least one marker id -> robot id")
        robots = list(markers.values())
        if len(set(robots)) != len(robots):
            raise ValueError(f"two markers map to the same robot: {markers}")
        for marker_id, robot in markers.items():
            if not (isinstance(marker_id, int) and marker_id >= 0) or not isinstance(robot, str) or not robot:
                raise ValueError(f"markers must map integer ids >= 0 to robot names, got {marker_id!r}: {robot!r}")
        self.markers = markers
        self.params = params
        self.tracks = {marker_id: Track(params) for marker_id in markers}
        self.unknown = 0
        self.latest_t = -math.inf

    def update(self, detections) -> dict:
        """Feed detections (any order, any markers); returns how many were accepted, rejected, ..."""
        summary = defaultdict(int)
        by_marker = defaultdict(lambda: defaultdict(list))
        for d in detections:
            if d.marker_id not in self.tracks:
                self.unknown += 1
                summary[UNKNOWN_MARKER] += 1
                continue
            if not all(math.isfinite(v) for v in (d.x, d.y, d.heading, d.t)):
                raise ValueError(f"detection with a non-finite value: {d}")
            by_marker[d.marker_id][d.t].append((d.x, d.y, d.heading))
        for marker_id, frames in by_marker.items():
            track = self.tracks[marker_id]
            for t in sorted(frames):
                outcome = track.offer(t, frames[t])
                summary[outcome] += len(frames[t]) if outcome in (REJECTED, DROPPED_OLD) else 1
                self.latest_t = max(self.latest_t, t)
        return dict(summary)

    def poses(self, t: float) -> dict:
        """Robot id -> TrackedPose at time ``t`` (predicted from the last update; lost robots hold their last fix)."""
        return {self.markers[m]: track.estimate(t, self.markers[m], m) for m, track in self.tracks.items()}
