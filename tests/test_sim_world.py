"""The simulated e-puck world: kinematics, walls, contacts, IR, determinism."""
import math

import numpy as np
import pytest

from sim_backend import ir
from sim_backend.backend import SimBackend
from controller.epuck import EpuckGeometry
from sim_backend.world import ARENAS_PER_SPACE

G = EpuckGeometry()


def single(pose=(0.5, 0.5, 0.0), size=(1.0, 1.0), seed=0):
    b = SimBackend(n_arenas=1, robots_per_arena=1, arena_size=size, seed=seed)
    b.place(0, pose)
    return b


def test_full_speed_moves_about_128_mm_per_second():
    b = single((0.2, 0.5, 0.0))
    b.set_wheel_speeds([[1000, 1000]])
    b.advance(0.5)
    x0 = b.poses()[0, 0]
    b.advance(1.0)
    speed = b.poses()[0, 0] - x0
    expected = 1000 * 2 * math.pi * G.wheel_radius / 1000
    assert expected == pytest.approx(0.1288, abs=1e-3)
    assert speed == pytest.approx(expected, rel=0.01)
    assert abs(b.poses()[0, 1] - 0.5) < 1e-6 and abs(b.poses()[0, 2]) < 1e-6


def test_opposite_wheel_speeds_turn_in_place_at_the_axle_rate():
    b = single((0.5, 0.5, 0.0))
    b.set_wheel_speeds([[-300, 300]])
    b.advance(0.2)
    h0 = b.poses()[0, 2]
    b.advance(0.5)
    rate = math.remainder(b.poses()[0, 2] - h0, 2 * math.pi) / 0.5
    expected = 2 * 300 * G.metres_per_step / G.axle
    assert rate == pytest.approx(expected, rel=0.01)
    assert np.hypot(*(b.poses()[0, :2] - 0.5)) < 1e-3


@pytest.mark.parametrize("heading, axis, limit", [(0.0, 0, 1.0), (math.pi, 0, 0.0), (math.pi / 2, 1, 1.0)])
def test_walls_stop_robots(heading, axis, limit):
    b = single((0.5, 0.5, heading))
    b.set_wheel_speeds([[1000, 1000]])
    b.advance(8.0)
    pos = b.poses()[0, axis]
    assert abs(pos - limit) >= G.body_radius - 1e-3


def test_robots_do_not_drive_through_each_other():
    b = SimBackend(n_arenas=1, robots_per_arena=2, arena_size=(1.0, 1.0))
    b.place(0, (0.4, 0.5, 0.0))
    b.place(1, (0.6, 0.5, math.pi))
    b.set_wheel_speeds([[800, 800], [800, 800]])
    b.advance(4.0)
    p = b.poses()
    assert np.hypot(*(p[1, :2] - p[0, :2])) >= 2 * G.body_radius - 1e-3


def test_ir_readings_follow_the_lookup_table_at_known_distances():
    for gap in (0.01, 0.015, 0.02, 0.03, 0.05):
        # robot facing the east wall; ps0/ps7 sit 30 mm ahead of the centre, 17 degrees off axis
        x = 1.0 - 0.030 - gap * math.cos(math.radians(17.2))
        b = single((x, 0.5, 0.0))
        reads = np.array([b.read_proximity()[0] for _ in range(400)])
        d = ir.ray_distances(b.poses().reshape(1, 1, 3), (1.0, 1.0), G.body_radius)[0, 0]
        expected = ir.raw_from_distance(d, np.zeros(8))
        assert d[0] == pytest.approx(gap, rel=0.02)
        for s in (0, 7):
            assert reads[:, s].mean() == pytest.approx(expected[s], rel=0.02), (gap, s)
        assert np.all(reads[:, 3] == reads[:, 3][0]) or reads[:, 3].mean() < 80   # rear: nothing but noise at floor


def test_same_seed_same_world_and_arena_alone_equals_arena_in_batch():
    def run(n_arenas, seeds):
        b = SimBackend(n_arenas=n_arenas, robots_per_arena=2, arena_seeds=seeds)
        for k in range(n_arenas):
            b.place(2 * k, (0.4, 0.5, 0.1))
            b.place(2 * k + 1, (0.6, 0.52, math.pi))
        out = []
        for t in range(60):
            b.set_wheel_speeds(np.tile([[500, 520], [480, 500]], (n_arenas, 1)))
            b.advance(0.1)
            out.append(b.read_proximity())
        return np.array(out), b.poses()
    alone_ir, alone_pose = run(1, [7])
    again_ir, again_pose = run(1, [7])
    batch_ir, batch_pose = run(3, [5, 7, 9])
    assert np.array_equal(alone_ir, again_ir) and np.array_equal(alone_pose, again_pose)
    assert np.array_equal(alone_ir[:, :, :], batch_ir[:, 2:4, :])
    assert np.array_equal(alone_pose, batch_pose[2:4])      # bit for bit: arenas share one binade
    # arena 65 lives in the second pymunk Space of a 66-arena world
    big_ir, big_pose = run(ARENAS_PER_SPACE + 2, list(range(ARENAS_PER_SPACE + 1)) + [7])
    last = slice(2 * (ARENAS_PER_SPACE + 1), 2 * (ARENAS_PER_SPACE + 2))
    assert np.array_equal(alone_ir, big_ir[:, last, :]) and np.array_equal(alone_pose, big_pose[last])


def test_place_rejects_poses_outside_the_arena():
    b = single()
    with pytest.raises(ValueError, match="outside arena"):
        b.place(0, (1.2, 0.5, 0.0))
    with pytest.raises(IndexError):
        b.place(3, (0.5, 0.5, 0.0))
