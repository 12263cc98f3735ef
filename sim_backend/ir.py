"""Simulated e-puck IR proximity sensors: geometry, ray casting, raw counts.

Model (Webots e-puck, see ``/work/shared/reference/epuck.md`` section 1.5):

* Geometry. Eight sensors, ps0 front-right clockwise to ps7 front-left, at
  the positions and headings of the Webots ``E-puck.proto`` (robot frame:
  x forward, y left, headings in radians counter-clockwise from forward).
  The sensors sit about 4 mm inside the 35.5 mm body radius.
* One ray per sensor (Webots' default for the e-puck sensor, whose aperture
  is only 0.1 rad). The ray starts at the sensor and goes along its heading;
  it stops at the first other robot of the same arena (a circle; a robot's
  own body is ignored) or where it leaves the arena rectangle [0, W] x [0, H]
  (walls are its border lines). Nothing within ``max_range`` -> ``inf``.
  A sensor inside another robot, or outside the rectangle (its robot pushed
  into a wall), reads distance 0. All objects reflect equally (Webots'
  red-level reflection factor is 1).
* Response. The Webots ``E-puckDistanceSensor.proto`` lookup table
  ("the outcome of calibrations performed on the real robot"), linearly
  interpolated; beyond the last row (7 cm) the reading stays at the last
  value, 67.19 (Webots' non-zero floor); at distance <= 0 it is 4095.
  Gaussian noise with std = (interpolated noise fraction) x value, then
  rounded and clipped to the firmware's 0..4095 like a real reading.

Because the sensors sit 2-4 mm inside the body, an obstacle touching the
body is still millimetres from the sensor, so contact never saturates:
two e-pucks touching head-on read about 1720 on ps0/ps7 (8.1 mm along the
ray); a wall touching the front reads about 2030 on ps0/ps7, 2330 on a
side sensor; at most about 3300 for a sensor aimed square at the wall.

Everything is numpy and vectorised over K arenas x M robots x 8 sensors.
Noise normals come from ``controller.rng`` (one counter-based stream per
arena), so an arena's readings depend only on its own seed, never on the
batch it runs in.
"""
from __future__ import annotations

import numpy as np

from controller.backend import IR_MAX_RAW, N_IR
from controller.rng import fill_normals


def _frozen(values) -> np.ndarray:
    a = np.array(values, dtype=np.float64)
    a.setflags(write=False)
    return a


# Webots E-puck.proto, ps0..ps7 (metres, robot frame x forward / y left).
SENSOR_POSITIONS = _frozen([
    (0.030, -0.010), (0.022, -0.025), (0.000, -0.031), (-0.030, -0.015),
    (-0.030, 0.015), (0.000, 0.031), (0.022, 0.025), (0.030, 0.010)])
# Headings derived from the proto rotations (radians CCW from forward).
SENSOR_HEADINGS = _frozen(np.deg2rad(
    [-17.2, -45.9, -90.0, -151.5, 151.2, 90.0, 45.8, 17.1]))

# Webots E-puckDistanceSensor.proto lookupTable: distance, value, noise.
LOOKUP_DISTANCE_M = _frozen(
    [0.0, 0.005, 0.01, 0.015, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07])
LOOKUP_VALUE = _frozen(
    [4095, 2133.33, 1465.73, 601.46, 383.84, 234.93, 158.03, 120, 104.09, 67.19])
LOOKUP_NOISE_FRACTION = _frozen(
    [0.002, 0.003, 0.007, 0.0406, 0.01472, 0.0241, 0.0287, 0.04225, 0.03065,
     0.04897])
MAX_RANGE_M = 0.07          # the table's last row

assert SENSOR_POSITIONS.shape == (N_IR, 2) and SENSOR_HEADINGS.shape == (N_IR,)
assert np.all(np.diff(LOOKUP_VALUE) < 0)    # monotone, so invertible


def raw_from_distance(distance, normals) -> np.ndarray:
    """Raw counts (int32) for sensor-to-obstacle distances in metres.

    ``normals`` are standard normals of the same shape as ``distance``
    (or anything that broadcasts to it; 0 gives the noise-free reading).
    ``inf`` (nothing in range) reads the table's floor, 67.19 plus noise.
    """
    d = np.asarray(distance, dtype=np.float64)
    if np.isnan(d).any():
        raise ValueError("distance contains NaN")
    value = np.interp(d, LOOKUP_DISTANCE_M, LOOKUP_VALUE)
    fraction = np.interp(d, LOOKUP_DISTANCE_M, LOOKUP_NOISE_FRACTION)
    noisy = value * (1.0 + fraction * np.asarray(normals, dtype=np.float64))
    return np.clip(np.rint(noisy), 0, IR_MAX_RAW).astype(np.int32)


def distance_for_raw(value):
    """Noise-free inverse of the table: the distance (m) that reads ``value``.

    For expressing raw thresholds as distances. Values above 4095 give 0;
    values below the floor (67.19) are read at every distance -> ``inf``.
    """
    v = np.asarray(value, dtype=np.float64)
    d = np.interp(v, LOOKUP_VALUE[::-1], LOOKUP_DISTANCE_M[::-1])
    return np.where(v < LOOKUP_VALUE[-1], np.inf, d)[()]


_UNIT_HEADINGS = _frozen(np.stack([np.cos(SENSOR_HEADINGS), np.sin(SENSOR_HEADINGS)], 1))


def sensor_rays(poses):
    """World origins and unit directions of every sensor ray.

    ``poses`` (..., 3) = (x, y, heading) -> (ox, oy, dx, dy), each (..., 8).
    """
    poses = np.asarray(poses, dtype=np.float64)
    x, y, th = poses[..., 0, None], poses[..., 1, None], poses[..., 2, None]
    c, s = np.cos(th), np.sin(th)
    px, py = SENSOR_POSITIONS.T
    ux, uy = _UNIT_HEADINGS.T
    return x + c * px - s * py, y + s * px + c * py, c * ux - s * uy, s * ux + c * uy


def _wall_distances(ox, oy, dx, dy, width, height):
    """Distance along each ray to where it leaves the rectangle.

    A sensor outside the rectangle (its robot pushed into a wall) is inside
    the wall: distance 0, like a sensor inside another robot.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        # the wall ahead on each axis; by sign bit, so a +-0 component gives +inf
        tx = (np.where(np.signbit(dx), 0.0, width) - ox) / dx
        ty = (np.where(np.signbit(dy), 0.0, height) - oy) / dy
    t = np.fmin(tx, ty)               # fmin: a 0/0 (ray along a wall) is ignored
    outside = (ox < 0) | (ox > width) | (oy < 0) | (oy > height)
    return np.where(outside, 0.0, t)


def _circle_distances(ox, oy, dx, dy, cx, cy, radius):
    """Distance along unit rays to a circle at (cx, cy); 0 if starting inside."""
    fx, fy = ox - cx, oy - cy
    b = fx * dx + fy * dy                         # f . d
    c = fx * fx + fy * fy - radius * radius       # > 0: origin outside
    disc = b * b - c
    t = -b - np.sqrt(np.maximum(disc, 0.0))       # nearer root of |f + t d| = r
    return np.where(c <= 0, 0.0, np.where((disc >= 0) & (t >= 0), t, np.inf))


def ray_distances(poses, arena_size, robot_radius, max_range=MAX_RANGE_M):
    """Distance (m) from every sensor to what its ray hits first.

    ``poses`` (K, M, 3): (x, y, heading) of M robots in each of K arenas, in
    the arena's own frame. ``arena_size`` = (W, H), or (K, 2) per arena.
    Returns (K, M, 8) float64; ``inf`` where nothing is within ``max_range``.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[2] != 3:
        raise ValueError(f"poses must be (arenas, robots, 3), got {poses.shape}")
    k = poses.shape[0]
    size = np.broadcast_to(np.asarray(arena_size, dtype=np.float64), (k, 2))
    ox, oy, dx, dy = sensor_rays(poses)
    t = _wall_distances(ox, oy, dx, dy, size[:, 0, None, None], size[:, 1, None, None])
    for shift in range(1, poses.shape[1]):       # every other robot, M-1 passes
        other = np.roll(poses, -shift, axis=1)
        t = np.minimum(t, _circle_distances(ox, oy, dx, dy, other[..., 0, None],
                                            other[..., 1, None], robot_radius))
    t[t > max_range] = np.inf
    return t


def read_raw(poses, arena_size, robot_radius, rng_state, max_range=MAX_RANGE_M):
    """Noisy raw counts (K, M, 8) int32 for ``poses`` (K, M, 3).

    ``rng_state`` (K, 2) uint64 (``controller.rng.new_state``), one row per
    arena, advanced in place by K x (M*8) normals.
    """
    t = ray_distances(poses, arena_size, robot_radius, max_range)
    if rng_state.shape != (t.shape[0], 2) or rng_state.dtype != np.uint64:
        raise ValueError(f"rng_state must be ({t.shape[0]}, 2) uint64, "
                         f"got {rng_state.shape} {rng_state.dtype}")
    normals = np.empty((t.shape[0], t.shape[1] * N_IR))
    fill_normals(rng_state, normals)
    return raw_from_distance(t, normals.reshape(t.shape))
