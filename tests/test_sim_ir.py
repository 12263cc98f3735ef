"""IR proximity model: lookup table, noise, ray casting (by hand and vs pymunk)."""
import math

import numpy as np
import pymunk
import pytest

from controller.rng import fill_normals, new_state
from sim_backend import ir

R = 0.0355                      # e-puck body radius
BIG = (1.0, 1.0)                # an arena whose walls are out of range


def one_arena(*poses):
    return np.array([poses], dtype=float)          # (1, M, 3)


def sensor_world(pose, i):
    """Sensor i's world position and unit heading, by plain trigonometry."""
    x, y, th = pose
    px, py = ir.SENSOR_POSITIONS[i]
    a = th + ir.SENSOR_HEADINGS[i]
    return ((x + px * math.cos(th) - py * math.sin(th),
             y + px * math.sin(th) + py * math.cos(th)), (math.cos(a), math.sin(a)))


def distance_to_circle(origin, direction, centre, radius):
    """Along the ray to the circle: foot of the perpendicular minus half chord."""
    vx, vy = centre[0] - origin[0], centre[1] - origin[1]
    q = vx * direction[0] + vy * direction[1]
    p2 = vx * vx + vy * vy - q * q
    return q - math.sqrt(radius * radius - p2)


# ---- lookup table ---------------------------------------------------------

def test_table_rows_and_midpoints_noise_free():
    raw = ir.raw_from_distance(ir.LOOKUP_DISTANCE_M, 0.0)
    assert raw.dtype == np.int32
    assert np.array_equal(raw, np.rint(ir.LOOKUP_VALUE))
    mid_d = 0.5 * (ir.LOOKUP_DISTANCE_M[:-1] + ir.LOOKUP_DISTANCE_M[1:])
    mid_v = 0.5 * (ir.LOOKUP_VALUE[:-1] + ir.LOOKUP_VALUE[1:])
    assert np.array_equal(ir.raw_from_distance(mid_d, np.zeros(9)), np.rint(mid_v))
    assert ir.raw_from_distance(0.0125, 0.0) == round((1465.73 + 601.46) / 2)


def test_out_of_table_distances():
    d = np.array([-0.01, 0.0, 0.07, 0.08, 10.0, np.inf])
    assert ir.raw_from_distance(d, 0.0).tolist() == [4095, 4095, 67, 67, 67, 67]
    with pytest.raises(ValueError):
        ir.raw_from_distance(np.nan, 0.0)


def test_reading_is_monotone_in_distance():
    raw = ir.raw_from_distance(np.linspace(-0.01, 0.1, 2001), 0.0)
    assert np.all(np.diff(raw) <= 0) and raw[0] == 4095 and raw[-1] == 67


def test_noise_std_is_the_table_fraction_of_the_value():
    n = 40_000
    normals = np.empty((1, n))
    fill_normals(new_state([11]), normals)
    for d, value, fraction in [(0.02, 383.84, 0.01472), (0.05, 120.0, 0.04225),
                               (0.01, 1465.73, 0.007)]:
        raw = ir.raw_from_distance(np.full(n, d), normals[0])
        assert abs(raw.std() / (fraction * value) - 1) < 0.10
        assert abs(raw.mean() - value) < 0.5
    # noise never leaves the firmware range
    assert ir.raw_from_distance(np.zeros(3), np.array([-1e4, 0, 1e4])).tolist() == [0, 4095, 4095]


def test_distance_for_raw_inverts_the_table():
    assert np.allclose(ir.distance_for_raw(ir.LOOKUP_VALUE), ir.LOOKUP_DISTANCE_M)
    values = np.arange(68, 4096)
    d = ir.distance_for_raw(values)
    assert np.all(np.diff(d) < 0)
    assert np.array_equal(ir.raw_from_distance(d, 0.0), values)
    d = np.linspace(0, 0.07, 701)
    v = np.interp(d, ir.LOOKUP_DISTANCE_M, ir.LOOKUP_VALUE)
    assert np.allclose(ir.distance_for_raw(v), d, atol=1e-12)
    assert ir.distance_for_raw(5000) == 0.0 and ir.distance_for_raw(50) == np.inf
    assert isinstance(ir.distance_for_raw(200), float)


# ---- ray casting by hand --------------------------------------------------

def test_robot_facing_another():
    a, b = (0.3, 0.4, 0.0), (0.39, 0.4, math.pi)       # centres 9 cm apart
    t = ir.ray_distances(one_arena(a, b), BIG, R)[0]
    for i in (0, 7):
        o, d = sensor_world(a, i)
        expected = distance_to_circle(o, d, b[:2], R)
        assert t[0, i] == pytest.approx(expected, abs=1e-12)
    # ps0 by hand: v = (0.06, 0.01), heading -17.2 deg
    c, s = math.cos(math.radians(17.2)), math.sin(math.radians(17.2))
    q = 0.06 * c - 0.01 * s
    assert t[0, 0] == pytest.approx(q - math.sqrt(R**2 - (0.06**2 + 0.01**2 - q**2)))
    assert 0.031 < t[0, 0] < 0.032
    assert np.all(np.isinf(t[0, 1:7]))                 # sides and rear see nothing
    assert np.allclose(t[1, [0, 7]], t[0, [7, 0]], atol=2e-4)   # near mirror image


def test_obstacle_exactly_on_a_ray_any_heading():
    for i, heading in [(0, 0.3), (3, -2.0), (5, 1.0), (6, 4.0)]:
        a = (0.5, 0.5, heading)
        o, d = sensor_world(a, i)
        b = (o[0] + 0.05 * d[0], o[1] + 0.05 * d[1], 0.0)
        t = ir.ray_distances(one_arena(a, b), BIG, R)[0, 0]
        assert t[i] == pytest.approx(0.05 - R, abs=1e-12)


def test_robot_near_walls():
    w, h = 0.5, 0.4
    t = ir.ray_distances(one_arena((0.1, 0.05, 0.0)), (w, h), R)[0, 0]
    assert t[2] == pytest.approx(0.05 - 0.031)                        # ps2 -> y = 0
    assert t[1] == pytest.approx(0.025 / math.sin(math.radians(45.9)))  # ps1 -> y = 0
    assert np.isinf(t[[0, 3, 4, 5, 6, 7]]).all()
    # rotated: heading +90 deg near the right wall, ps2 now points to +x
    t = ir.ray_distances(one_arena((w - 0.06, 0.2, math.pi / 2)), (w, h), R)[0, 0]
    assert t[2] == pytest.approx(0.06 - 0.031)
    assert t[5] == np.inf                                            # x = 0 is far
    # heading 180 deg near the left wall: front sensors at 3 cm from centre
    t = ir.ray_distances(one_arena((0.05, 0.2, math.pi)), (w, h), R)[0, 0]
    assert t[0] == pytest.approx(0.02 / math.cos(math.radians(17.2)))
    assert t[7] == pytest.approx(0.02 / math.cos(math.radians(17.1)))


def test_own_body_is_ignored():
    t = ir.ray_distances(one_arena((0.5, 0.5, 0.7)), BIG, R)
    assert t.shape == (1, 1, 8) and np.isinf(t).all()
    t = ir.ray_distances(one_arena((0.3, 0.3, 0.0), (0.7, 0.7, 1.0)), BIG, R)
    assert np.isinf(t).all()


def test_range_limit():
    a = (0.3, 0.5, 0.0)
    o, d = sensor_world(a, 0)
    b = (o[0] + (0.08 + R) * d[0], o[1] + (0.08 + R) * d[1], 0.0)   # 8 cm away
    assert ir.ray_distances(one_arena(a, b), BIG, R)[0, 0, 0] == np.inf
    t = ir.ray_distances(one_arena(a, b), BIG, R, max_range=0.1)[0, 0, 0]
    assert t == pytest.approx(0.08)


def test_sensor_inside_another_robot_reads_zero():
    t = ir.ray_distances(one_arena((0.5, 0.5, 0.0), (0.55, 0.5, 0.0)), BIG, R)
    o, _ = sensor_world((0.5, 0.5, 0.0), 0)
    assert math.dist(o, (0.55, 0.5)) < R and t[0, 0, 0] == 0.0
    assert ir.raw_from_distance(t, 0.0)[0, 0, 0] == 4095


def test_sensor_outside_the_arena_is_inside_the_wall():
    t = ir.ray_distances(one_arena((0.02, 0.05, 0.0)), (0.5, 0.4), R)[0, 0]
    assert t[3] == t[4] == 0.0 and t[2] == pytest.approx(0.05 - 0.031)
    assert np.isinf(t[[0, 7]]).all()


def test_contact_reading_is_well_below_saturation():
    touching = one_arena((0.3, 0.5, 0.0), (0.3 + 2 * R, 0.5, math.pi))
    raw = ir.read_raw(touching, BIG, R, new_state([0]))[0, 0]
    assert 1650 < raw[0] < 1800 and 1650 < raw[7] < 1800     # 8.1 mm, not 0
    at_wall = ir.ray_distances(one_arena((R, 0.5, math.pi)), BIG, R)[0, 0]
    assert at_wall[0] == pytest.approx((R - 0.030) / math.cos(math.radians(17.2)))


def test_per_arena_sizes_and_shapes():
    poses = np.array([[(0.1, 0.05, 0.0)], [(0.1, 0.05, 0.0)]])
    t = ir.ray_distances(poses, [(0.5, 0.4), (0.5, 0.1)], R)
    assert np.isinf(t[0, 0, 5]) and t[1, 0, 5] == pytest.approx(0.1 - 0.05 - 0.031)
    assert t[0, 0, 2] == t[1, 0, 2] == pytest.approx(0.05 - 0.031)
    with pytest.raises(ValueError):
        ir.ray_distances(np.zeros((2, 3)), BIG, R)


# ---- cross-check against pymunk -------------------------------------------

def pymunk_distances(arena_poses, size, radius, max_range):
    """Same rays through a pymunk Space: circles, zero-width Segment walls."""
    w, h = size
    space = pymunk.Space()
    corners = [(0, 0), (w, 0), (w, h), (0, h)]
    for p, q in zip(corners, corners[1:] + corners[:1]):
        space.add(pymunk.Segment(space.static_body, p, q, 0.0))
    for j, (x, y, _) in enumerate(arena_poses):
        body = pymunk.Body(body_type=pymunk.Body.STATIC)
        body.position = (x, y)
        circle = pymunk.Circle(body, radius)
        circle.filter = pymunk.ShapeFilter(group=j + 1)
        space.add(body, circle)
    out = np.full((len(arena_poses), 8), np.inf)
    for j, pose in enumerate(arena_poses):
        for i in range(8):
            o, d = sensor_world(pose, i)
            end = (o[0] + max_range * d[0], o[1] + max_range * d[1])
            hit = space.segment_query_first(o, end, 0.0, pymunk.ShapeFilter(group=j + 1))
            if hit is not None:
                out[j, i] = hit.alpha * max_range
    return out


@pytest.mark.parametrize("max_range", [ir.MAX_RANGE_M, 0.3])
def test_agrees_with_pymunk_segment_queries(max_range):
    rng = np.random.default_rng(3)
    k, m, size = 30, 3, (0.25, 0.2)
    poses = np.empty((k, m, 3))
    poses[..., 0] = rng.uniform(R, size[0] - R, (k, m))
    poses[..., 1] = rng.uniform(R, size[1] - R, (k, m))
    poses[..., 2] = rng.uniform(-math.pi, math.pi, (k, m))
    ours = ir.ray_distances(poses, size, R, max_range)
    hits = 0
    for a in range(k):
        ref = pymunk_distances(poses[a], size, R, max_range)
        assert np.array_equal(np.isinf(ours[a]), np.isinf(ref))
        finite = np.isfinite(ref)
        assert np.allclose(ours[a][finite], ref[finite], rtol=0, atol=1e-6)
        hits += finite.sum()
    assert hits > 100


# ---- noise stream: batch independence and determinism ---------------------

def random_poses(k, m, seed):
    rng = np.random.default_rng(seed)
    poses = np.empty((k, m, 3))
    poses[..., :2] = rng.uniform(R, 0.2 - R, (k, m, 2))
    poses[..., 2] = rng.uniform(-math.pi, math.pi, (k, m))
    return poses


def test_read_raw_is_batch_independent_and_deterministic():
    poses = random_poses(4, 2, 5)
    seeds = [10, 11, 12, 13]
    state = new_state(seeds)
    batch = [ir.read_raw(poses, (0.2, 0.2), R, state) for _ in range(3)]
    assert batch[0].shape == (4, 2, 8) and batch[0].dtype == np.int32
    assert not np.array_equal(batch[0], batch[1])            # the stream advances
    alone_state = new_state([12])
    alone = [ir.read_raw(poses[2:3], (0.2, 0.2), R, alone_state) for _ in range(3)]
    for b, a in zip(batch, alone):
        assert np.array_equal(b[2:3], a)
    again = new_state(seeds)
    assert np.array_equal(ir.read_raw(poses, (0.2, 0.2), R, again), batch[0])
    with pytest.raises(ValueError):
        ir.read_raw(poses, (0.2, 0.2), R, new_state([1, 2]))
