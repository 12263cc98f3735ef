"""Arenas of more than two e-pucks: placement, contacts, IR between all robots, batch independence."""
import math
from pathlib import Path

import numpy as np
import pytest

from sim_backend import ir
from sim_backend.backend import SimBackend
from sim_backend.epuck import EpuckGeometry
from sim_backend.world import start_positions
from tests.test_sim_ir import pymunk_distances

G = EpuckGeometry()


def gaps(xy):
    """Every centre-to-centre distance of an arena's robots (n, 2)."""
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    return d[np.triu_indices(len(xy), 1)]


@pytest.mark.parametrize("n", [3, 8, 20, 32])
def test_a_new_world_spreads_its_robots_over_the_arena(n):
    world = SimBackend(n_arenas=2, robots_per_arena=n, arena_size=(2.0, 2.0))
    poses = world.poses().reshape(2, n, 3)
    np.testing.assert_array_equal(poses[0], poses[1])                 # every arena alike, in its own frame
    xy = poses[0, :, :2]
    assert gaps(xy).min() > 4 * G.body_radius                       # a body's width between any two
    assert (xy > G.body_radius).all() and (xy < 2.0 - G.body_radius).all()
    assert world.robot_ids[n] == "a1/r0" and world.robot_ids[-1] == f"a1/r{n - 1}"


def test_one_and_two_robots_start_as_they_always_did():
    for n in (1, 2):                                                # a row across the middle, as before
        for w, h in ((1.2, 1.0), (2.0, 2.0), (1.0, 0.3)):
            row = [[w * (m + 1) / (n + 1), h / 2] for m in range(n)]
            np.testing.assert_array_equal(start_positions(n, (w, h), G.body_radius), row)
    with pytest.raises(ValueError, match="too small for 20 e-pucks"):
        SimBackend(robots_per_arena=20, arena_size=(1.0, 0.2))


def test_eight_robots_driving_at_each_other_jam_and_never_pass_through():
    world = SimBackend(n_arenas=1, robots_per_arena=8, arena_size=(1.0, 1.0))
    bearings = 2 * math.pi * np.arange(8) / 8
    for m, a in enumerate(bearings):                                # a ring, everyone facing the centre
        world.place(m, (0.5 + 0.3 * math.cos(a), 0.5 + 0.3 * math.sin(a), a + math.pi))
    world.set_wheel_speeds(np.full((8, 2), 800.0))
    closest = []
    for _ in range(60):
        world.advance(0.1)
        xy = world.poses()[:, :2]
        closest.append(gaps(xy).min())
        around = np.arctan2(xy[:, 1] - 0.5, xy[:, 0] - 0.5)
        assert np.abs(np.angle(np.exp(1j * (around - bearings)))).max() < 0.05   # each keeps its side
    # all eight arriving in one 50 ms physics step overlap for a moment (measured: 8 mm), then the
    # contacts push them apart to pymunk's collision slop (0.2 mm) while they keep pushing
    assert min(closest) > 1.5 * G.body_radius
    assert min(closest[30:]) > 2 * G.body_radius - 1e-3 and max(closest[30:]) < 2 * G.body_radius


def test_every_robot_sees_the_robots_around_it():
    world = SimBackend(n_arenas=1, robots_per_arena=5, arena_size=(1.0, 1.0))
    centre = (0.5, 0.5)
    world.place(0, (*centre, 0.0))
    gap = 2 * G.body_radius + 0.02                                  # 2 cm between bodies: well within IR range
    for m, heading in zip(range(1, 5), (0.0, math.pi / 2, math.pi, -math.pi / 2)):
        world.place(m, (centre[0] + gap * math.cos(heading), centre[1] + gap * math.sin(heading),
                        heading + math.pi))                       # facing the centre robot
    raw = world.read_proximity()
    floor = ir.raw_from_distance(np.inf, 0.0)                       # 67: nothing in range (noise: 5 %)
    assert (raw[0, [0, 7, 2, 5]] > 2 * floor).all()                 # the robots ahead, right and left
    assert (raw[1:, [0, 7]] > 2 * floor).all()                      # each outer one: the centre one ahead
    # what each robot's sensors see among all robots is, sensor by sensor, the nearest of what they see of
    # each other robot alone
    poses = world.poses()
    together = ir.ray_distances(poses[None], (1.0, 1.0), G.body_radius)[0]
    for m in range(5):
        alone = [ir.ray_distances(poses[[m, o]][None], (1.0, 1.0), G.body_radius)[0, 0] for o in range(5) if o != m]
        np.testing.assert_array_equal(together[m], np.min(alone, axis=0))


@pytest.mark.parametrize("max_range", [ir.MAX_RANGE_M, 0.3])
def test_crowded_arena_rays_agree_with_pymunk(max_range):
    """Robots close together and far apart: skipping the far ones before casting changes no distance."""
    rng = np.random.default_rng(8)
    k, m, size = 6, 32, (1.0, 1.0)
    xy = start_positions(m, size, G.body_radius)
    poses = np.empty((k, m, 3))
    poses[..., :2] = xy + rng.uniform(-0.04, 0.04, (k, m, 2))       # a jittered grid 14 cm apart
    poses[..., 2] = rng.uniform(-math.pi, math.pi, (k, m))
    ours = ir.ray_distances(poses, size, G.body_radius, max_range)
    robot_hits = 0
    for a in range(k):
        ref = pymunk_distances(poses[a], size, G.body_radius, max_range)
        assert np.array_equal(np.isinf(ours[a]), np.isinf(ref))
        finite = np.isfinite(ref)
        assert np.allclose(ours[a][finite], ref[finite], rtol=0, atol=1e-6)
        robot_hits += finite.sum()
    assert robot_hits > 100


def test_an_arena_of_eight_alone_equals_it_in_a_batch():
    def run(seeds):
        world = SimBackend(n_arenas=len(seeds), robots_per_arena=8, arena_size=(1.0, 1.0), arena_seeds=seeds)
        speeds = np.tile(np.linspace(200, 900, 16).reshape(8, 2), (len(seeds), 1))
        out = []
        for _ in range(30):
            world.set_wheel_speeds(speeds)
            world.advance(0.1)
            out.append(world.read_proximity()[-8:])
        return np.array(out), world.poses()[-8:]
    alone, batch = run([4]), run([1, 2, 4])
    np.testing.assert_array_equal(alone[0], batch[0])
    np.testing.assert_array_equal(alone[1], batch[1])


def test_tracked_proximity_sees_every_tracked_robot_of_the_arena():
    from firmware_bridge.perception import NOTHING, TrackedProximity

    world = SimBackend(n_arenas=1, robots_per_arena=6, arena_size=(2.0, 2.0), seed=1)
    poses = world.poses()
    tracked = TrackedProximity(7, (2.0, 2.0))            # robot 6 is never tracked: no obstacle
    for m in range(6):
        tracked.update(m, 1.0, poses[m])
    truth = ir.ray_distances(poses[None], (2.0, 2.0), G.body_radius)[0]
    for m in range(6):                                   # the simulator's noise-free counts of each robot
        np.testing.assert_array_equal(tracked.counts(m), ir.raw_from_distance(truth[m], 0.0).astype(float))
    tracked.update(1, 2.0, poses[0] + (2 * G.body_radius + 0.02, 0.0, np.pi))   # robot 1 now faces robot 0
    assert tracked.counts(0)[[0, 7]].min() > 2 * NOTHING and tracked.counts(1)[[0, 7]].min() > 2 * NOTHING
    assert tracked.counts(6).tolist() == [NOTHING] * 8 and tracked.unknown == 1


def test_a_lab_of_six_robots_loads_with_a_start_pose_each(tmp_path):
    from firmware_bridge.config import ConfigError, load_lab, require_start_poses

    robot = (Path(__file__).resolve().parents[1] / "hw_configs/emulated_lab/robots/emu-0.toml").read_text()
    for i in range(6):
        (tmp_path / f"r{i}.toml").write_text(robot.replace('"emu-0"', f'"emu-{i}"').replace("marker_id = 0",
                                                                                            f"marker_id = {i}"))
    poses = "".join(f"[[start_poses]]\nx = {x}\ny = {y}\nheading_deg = 0\n\n"
                    for x, y in start_positions(6, (2.0, 2.0), G.body_radius))
    text = (f"robots = {[f'r{i}.toml' for i in range(6)]}\n".replace("'", '"')
            + '[lab]\nname = "six"\n\n[arena]\nwidth_m = 2.0\nheight_m = 2.0\n\n')
    (tmp_path / "lab.toml").write_text(text + poses)
    lab = load_lab(tmp_path / "lab.toml")
    require_start_poses(lab)
    assert [r.id for r in lab.robots] == [f"emu-{i}" for i in range(6)] and len(lab.start_poses) == 6
    (tmp_path / "lab.toml").write_text(text + poses.rsplit("[[start_poses]]", 1)[0])
    with pytest.raises(ConfigError, match="start_poses: 5 given for 6 robots"):
        require_start_poses(load_lab(tmp_path / "lab.toml"))


def test_robot_prefixes_group_by_arena_whatever_the_number_of_robots():
    from controller.topics import arena_of, arenas, robot_prefix

    ids = SimBackend(n_arenas=3, robots_per_arena=5).robot_ids
    groups = arenas([robot_prefix(r) for r in ids])
    assert [len(g) for g in groups] == [5, 5, 5] and groups[2][4] == "epuck/a2/r4"
    assert arenas([robot_prefix(r, "lab") for r in ("epuck-3", "epuck-7", "epuck-9")]) == [
        ["epuck/lab/epuck-3", "epuck/lab/epuck-7", "epuck/lab/epuck-9"]]
    with pytest.raises(ValueError, match="expected epuck/<arena>/<robot>"):
        arena_of("epuck/a0")
