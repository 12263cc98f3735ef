"""Simulated e-puck IR proximity sensors: geometry, ray casting, raw counts.

Model (Webots e-puck, see the shared reference ``epuck.md`` section 1.5):

* Geometry. Eight sensors, ps0 front-right clockwise to ps7 front-left, at
  the positions and headings of the Webots ``E-puck.proto`` (robot frame:
  x forward, y left, headings in radians counter-clockwise from forward;
  stated in ``controller.epuck``).
  The sensors sit about 4 mm inside the 35.5 mm body radius.
* One ray per sensor (Webots' default for the e-puck sensor, whose aperture
  is only 0.1 rad). The ray starts at the sensor and goes along its heading;
  it stops at the first other robot of the same arena (a circle; a robot's
  own body is ignored) or where it leaves the arena rectangle [0, W] x [0, H]
  (walls are its border lines). Nothing within ``max_range`` -> ``inf``.
  A sensor inside another robot, or outside the rectangle (its robot pushed
  into a wall), reads distance 0. Walls reflect as the table's obstacle
  (Webots' reflection factor 1). Another robot reflects as its *kind* says
  (``REFLECTANCE``, per robot, default 1 = as a wall): Webots' infra-red
  model divides the distance by the target's reflection factor before the
  lookup (DistanceSensor documentation; shared reference epuck.md §1.5), so a
  robot of factor f at distance d reads as a wall at d / f.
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

Ray casting and counts are compiled loops over K arenas x M robots x 8 sensors; a
sensor's ray is tested only against the robots near enough to be within its range.
Noise normals come from ``controller.rng`` (one counter-based stream per
arena), so an arena's readings depend only on its own seed, never on the
batch it runs in.
"""
from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

from controller.epuck import IR_HEADINGS_RAD as SENSOR_HEADINGS, IR_MAX_RAW, IR_POSITIONS_M as SENSOR_POSITIONS, N_IR
from controller.epuck import TOF_POSITION_M as TOF_POSITION, frozen_array as _frozen
from controller.rng import gaussian


# Webots E-puckDistanceSensor.proto lookupTable: distance, value, noise.
LOOKUP_DISTANCE_M = _frozen(
    [0.0, 0.005, 0.01, 0.015, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07])
LOOKUP_VALUE = _frozen(
    [4095, 2133.33, 1465.73, 601.46, 383.84, 234.93, 158.03, 120, 104.09, 67.19])
LOOKUP_NOISE_FRACTION = _frozen(
    [0.002, 0.003, 0.007, 0.0406, 0.01472, 0.0241, 0.0287, 0.04225, 0.03065,
     0.04897])
MAX_RANGE_M = 0.07          # the table's last row

# Reflection factor of a robot seen by another robot's IR. Webots: f = 0.2 + 0.8 * red_level *
# (1 - 0.5 * roughness) * (1 - 0.5 * occlusion), so 0.2 for a surface that returns no red/IR light.
# "clear": a bare e-puck, whose clear plastic shell returns little IR (thesis §7.7.4: they "cannot
# reliably see each other"); 0.2 is that formula's floor, an assumption, not a measurement: measure
# the real curve with `python -m firmware_bridge calibrate --partner`. "skirt": an e-puck wearing a
# reflective skirt (the route of Longchamp et al. 2007, cited in §7.7.4): reflects as the table's
# obstacle.
REFLECTANCE = {"skirt": 1.0, "clear": 0.2}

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


@njit(cache=True, error_model="numpy")
def _cast(poses, sizes, radius, max_range, positions, units, reflect, casters, out):
    """Compiled ray casting: out[k, i, s] = distance from sensor s of robot casters[i] in arena k to its first hit.

    Walls: where the ray leaves [0, W] x [0, H] (a sensor outside the rectangle is inside the wall: 0).
    Other robots of the arena: circles (a sensor inside one: 0); the robot's own body is ignored, and
    so is every robot too far to be within max_range. A robot hit is at distance / reflect[k, o] (its
    reflection factor). Beyond max_range: inf.
    """
    n_arenas, n_robots = poses.shape[0], poses.shape[1]
    r2 = radius * radius
    # a robot whose centre is farther than this from another's cannot be within max_range of its sensors:
    # skipping it before casting changes no reading (what lies beyond max_range reads inf either way)
    reach = 0.0
    for s in range(positions.shape[0]):
        reach = max(reach, math.hypot(positions[s, 0], positions[s, 1]))
    reach = (reach + max_range + radius) * (1.0 + 1e-9)     # a hair more, for rounding
    reach2 = reach * reach
    near = np.empty(n_robots, dtype=np.int64)
    for k in range(n_arenas):
        width, height = sizes[k, 0], sizes[k, 1]
        for ci in range(casters.shape[0]):
            m = casters[ci]
            n_near = 0
            for o in range(n_robots):
                ex, ey = poses[k, o, 0] - poses[k, m, 0], poses[k, o, 1] - poses[k, m, 1]
                if o != m and ex * ex + ey * ey <= reach2:
                    near[n_near] = o
                    n_near += 1
            c, sn = math.cos(poses[k, m, 2]), math.sin(poses[k, m, 2])
            for s in range(positions.shape[0]):
                px, py = positions[s, 0], positions[s, 1]
                ox = poses[k, m, 0] + c * px - sn * py
                oy = poses[k, m, 1] + sn * px + c * py
                dx = c * units[s, 0] - sn * units[s, 1]
                dy = sn * units[s, 0] + c * units[s, 1]
                if ox < 0.0 or ox > width or oy < 0.0 or oy > height:
                    t = 0.0
                else:
                    t = math.inf
                    if dx != 0.0:                      # a ray along a wall never meets it
                        t = ((0.0 if dx < 0.0 else width) - ox) / dx
                    if dy != 0.0:
                        t = min(t, ((0.0 if dy < 0.0 else height) - oy) / dy)
                factor = 1.0
                for i in range(n_near):
                    o = near[i]
                    fx, fy = ox - poses[k, o, 0], oy - poses[k, o, 1]
                    b = fx * dx + fy * dy
                    cc = fx * fx + fy * fy - r2
                    if cc <= 0.0:
                        t, factor = 0.0, 1.0
                    else:
                        disc = b * b - cc
                        if disc >= 0.0:
                            hit = -b - math.sqrt(disc)
                            if 0.0 <= hit < t * factor:      # t * factor: the true distance
                                t, factor = hit / reflect[k, o], reflect[k, o]
                out[k, ci, s] = math.inf if t > max_range else t


@njit(cache=True)
def _interp(x, xp, fp):
    """np.interp for increasing xp (clamped at both ends)."""
    if x <= xp[0]:
        return fp[0]
    last = xp.shape[0] - 1
    if x >= xp[last]:
        return fp[last]
    i = 1
    while xp[i] < x:
        i += 1
    f = (x - xp[i - 1]) / (xp[i] - xp[i - 1])
    return fp[i - 1] + f * (fp[i] - fp[i - 1])


@njit(cache=True)
def _raw_counts(distances, rng, table_d, table_v, table_f, out):
    """Noisy raw counts from distances; arena k's normals come from rng row k, in (robot, sensor) order."""
    for k in range(distances.shape[0]):
        for m in range(distances.shape[1]):
            for s in range(distances.shape[2]):
                d = distances[k, m, s]
                value = _interp(d, table_d, table_v)
                noisy = value * (1.0 + _interp(d, table_d, table_f) * gaussian(rng, k))
                out[k, m, s] = min(max(np.rint(noisy), 0.0), float(IR_MAX_RAW))


def _checked_poses(poses) -> np.ndarray:
    poses = np.ascontiguousarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[2] != 3:
        raise ValueError(f"poses must be (arenas, robots, 3), got {poses.shape}")
    if not math.isfinite(poses.sum()) and not np.all(np.isfinite(poses)):   # one reduction when all is well
        raise ValueError("poses must be finite")
    return poses


def reflectance_array(reflectance, n_arenas: int, n_robots: int) -> np.ndarray:
    """(K, M) reflection factors from None (all 1), a number, one per robot (K*M, arena-major) or (K, M)."""
    shape = (n_arenas, n_robots)
    if reflectance is None:
        return np.ones(shape)
    if (type(reflectance) is np.ndarray and reflectance.shape == shape and reflectance.dtype == np.float64
            and reflectance.flags.c_contiguous and 0 < reflectance.min() and reflectance.max() <= 1):
        return reflectance               # the per-tick case (a backend's own array): no copy, two reductions
    r = np.asarray(reflectance, dtype=np.float64)
    if r.ndim == 1 and r.size == n_arenas * n_robots:
        r = r.reshape(shape)
    try:
        r = np.ascontiguousarray(np.broadcast_to(r, shape))
    except ValueError:
        raise ValueError(f"robot reflectance must be a number, {n_arenas * n_robots} numbers or {shape}, "
                         f"got shape {r.shape}") from None
    if not np.all((r > 0) & (r <= 1)):
        raise ValueError(f"robot reflectance must be in (0, 1], got {np.unique(r)}")
    return r


@functools.lru_cache(maxsize=None)
def _every_robot(m: int) -> np.ndarray:
    casters = np.arange(m, dtype=np.int64)
    casters.setflags(write=False)           # shared by every call
    return casters


def ray_distances(poses, arena_size, robot_radius, max_range=MAX_RANGE_M, reflectance=None, robots=None):
    """Distance (m) from every sensor to what its ray hits first, as the IR sees it.

    ``poses`` (K, M, 3): (x, y, heading) of M robots in each of K arenas, in
    the arena's own frame. ``arena_size`` = (W, H), or (K, 2) per arena.
    ``reflectance``: None (every robot reflects as a wall) or the reflection
    factor of each robot, broadcast to (K, M); a robot hit at distance d
    counts as d / factor. ``robots``: the indices of the robots whose sensors
    are wanted (None: all M), the others being only obstacles. Returns
    (K, M or len(robots), 8) float64; ``inf`` where nothing is within ``max_range``.
    """
    poses = _checked_poses(poses)
    k = poses.shape[0]
    sizes = np.asarray(arena_size, dtype=np.float64)
    if sizes.shape != (k, 2) or not sizes.flags.c_contiguous:
        sizes = np.ascontiguousarray(np.broadcast_to(sizes, (k, 2)))
    if robots is None:
        casters = _every_robot(poses.shape[1])
    else:
        casters = np.asarray(robots).reshape(-1).astype(np.int64)
        if casters.size and not (0 <= casters.min() and casters.max() < poses.shape[1]):
            raise ValueError(f"robots must be indices below {poses.shape[1]}, got {casters.tolist()}")
    out = np.empty((k, casters.size, N_IR))
    _cast(poses, sizes, float(robot_radius), float(max_range), SENSOR_POSITIONS, _UNIT_HEADINGS,
          reflectance_array(reflectance, *poses.shape[:2]), casters, out)
    return out


TOF_UNIT = _frozen([(1.0, 0.0)])           # the time-of-flight ray looks straight ahead
TOF_MAX_RANGE_M = 2.0       # VL53L0X default ranging mode, about 2 m


def front_distance(poses, arena_size, robot_radius, max_range=TOF_MAX_RANGE_M):
    """(K, M) distance (m) straight ahead of each robot to the first wall or robot (inf beyond range)."""
    poses = _checked_poses(poses)
    k = poses.shape[0]
    sizes = np.ascontiguousarray(np.broadcast_to(np.asarray(arena_size, dtype=np.float64), (k, 2)))
    out = np.empty((k, poses.shape[1], 1))
    _cast(poses, sizes, float(robot_radius), float(max_range), TOF_POSITION, TOF_UNIT, np.ones(poses.shape[:2]),
          np.arange(poses.shape[1], dtype=np.int64), out)
    return out[..., 0]


def read_raw(poses, arena_size, robot_radius, rng_state, max_range=MAX_RANGE_M, reflectance=None):
    """Noisy raw counts (K, M, 8) int32 for ``poses`` (K, M, 3).

    ``rng_state`` (K, 2) uint64 (``controller.rng.new_state``), one row per
    arena, advanced in place by K x (M*8) normals. ``reflectance``: as ray_distances.
    """
    t = ray_distances(poses, arena_size, robot_radius, max_range, reflectance)
    if rng_state.shape != (t.shape[0], 2) or rng_state.dtype != np.uint64:
        raise ValueError(f"rng_state must be ({t.shape[0]}, 2) uint64, "
                         f"got {rng_state.shape} {rng_state.dtype}")
    out = np.empty(t.shape, dtype=np.int32)
    _raw_counts(t, rng_state, LOOKUP_DISTANCE_M, LOOKUP_VALUE, LOOKUP_NOISE_FRACTION, out)
    return out
