"""Homing: the go-to-pose law, and home() driving simulated e-pucks from tracked (camera + Kalman) poses."""
import ast
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.homing import DONE, DRIVE, HOME, NEEDS_A_HAND, TURN, HomingParams, go_to_pose, home, wheel_speeds
from firmware_bridge.tracker import LOST, PoseTracker
from sim_backend.backend import SimBackend
from sim_backend.overhead_camera import CameraParams, OverheadCamera

P = HomingParams()
FPS = 30


class TrackedSim:
    """A simulator seen only through the overhead camera and the tracker: what a lab gives homing."""

    def __init__(self, sim, markers, seed=0, camera=CameraParams()):
        self.sim = sim
        self.robot_ids = sim.robot_ids
        self.camera = OverheadCamera(markers, camera, seed=seed)
        self.tracker = PoseTracker(dict(zip(markers, sim.robot_ids)))
        self.hidden = set()                      # markers the camera cannot see (a hand over the robot)

    def set_wheel_speeds(self, speeds):
        self.sim.set_wheel_speeds(speeds)

    def time(self):
        return self.sim.time()

    def advance(self, dt):
        n = max(1, round(dt * FPS))
        for _ in range(n):
            self.sim.advance(dt / n)
            for frame in self.camera.step(self.sim.time(), self.sim.poses()):
                self.tracker.update([d for d in frame.detections if d.marker_id not in self.hidden])

    def get_pose(self, i):
        pose = self.tracker.poses(self.sim.time())[self.robot_ids[i]]
        return None if pose.status == LOST else pose.pose


def true_errors(sim, targets):
    poses = sim.poses()
    return [(math.hypot(p[0] - t[0], p[1] - t[1]), abs(math.remainder(p[2] - t[2], 2 * math.pi)))
            for p, t in zip(poses, targets)]


# ---- the control law ---------------------------------------------------------------------------

def test_wheel_speeds_use_the_e_puck_geometry():
    assert P.metres_per_step == pytest.approx(2 * math.pi * 0.0205 / 1000)
    assert wheel_speeds(0.1288, 0.0) == pytest.approx((1000.0, 1000.0), rel=1e-3)     # 0.129 m/s = full speed
    left, right = wheel_speeds(0.0, 1.0)                                                # CCW on the spot
    assert left == -right and right == pytest.approx(0.5 * 0.053 / P.metres_per_step)
    assert max(map(abs, wheel_speeds(0.3, 5.0))) == pytest.approx(1000.0)              # scaled down, ratio kept


def test_go_to_pose_phases():
    ahead = go_to_pose((0.2, 0.5, 0.0), (0.6, 0.5, 0.0))
    assert ahead.phase == DRIVE and ahead.left == ahead.right == pytest.approx(P.cruise_steps)
    behind = go_to_pose((0.6, 0.5, 0.0), (0.2, 0.5, 0.0))
    assert behind.phase == DRIVE and behind.left == -behind.right != 0                  # turns round first
    close_behind = go_to_pose((0.23, 0.5, 0.0), (0.2, 0.5, 0.0))
    assert close_behind.left == close_behind.right < 0                                  # backs up 3 cm
    turn = go_to_pose((0.2, 0.5, 0.0), (0.2, 0.5, 1.0))
    assert turn.phase == TURN and turn.right > 0 > turn.left                            # CCW to +1 rad
    assert go_to_pose((0.2, 0.5, 3.0), (0.2, 0.5, -3.0)).right > 0                      # the short way, through pi
    done = go_to_pose((0.205, 0.5, 0.05), (0.2, 0.5, 0.0))
    assert (done.phase, done.left, done.right) == (DONE, 0.0, 0.0)
    # hysteresis: a robot turning on the spot 1.5 cm off is not sent back to drive; a new one would be
    assert go_to_pose((0.215, 0.5, 0.0), (0.2, 0.5, 1.0), phase=TURN).phase == TURN
    assert go_to_pose((0.215, 0.5, 0.0), (0.2, 0.5, 1.0), phase=DRIVE).phase == DRIVE
    with pytest.raises(ValueError, match="finite"):
        go_to_pose((math.nan, 0, 0), (0, 0, 0))
    with pytest.raises(ValueError, match="phase"):
        go_to_pose((0, 0, 0), (0, 0, 0), phase="fly")
    with pytest.raises(ValueError, match="cruise_steps"):
        HomingParams(cruise_steps=1200)


coordinate = st.floats(-2.0, 2.0, allow_nan=False)
angle = st.floats(-20.0, 20.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(pose=st.tuples(coordinate, coordinate, angle), target=st.tuples(coordinate, coordinate, angle),
       phase=st.sampled_from([DRIVE, TURN, DONE]))
def test_commands_are_always_within_the_firmware_limits(pose, target, phase):
    cmd = go_to_pose(pose, target, phase=phase)
    assert math.isfinite(cmd.left) and math.isfinite(cmd.right)
    assert abs(cmd.left) <= 1000.0 + 1e-9 and abs(cmd.right) <= 1000.0 + 1e-9
    assert (cmd.phase == DONE) == (cmd.left == cmd.right == 0.0)


def test_controller_homing_imports_no_other_package():
    tree = ast.parse(Path(__file__).resolve().parent.parent.joinpath("controller/homing.py").read_text())
    imported = {alias.name.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.Import)
                for alias in node.names}
    imported |= {node.module.split(".")[0] for node in ast.walk(tree)
                 if isinstance(node, ast.ImportFrom) and node.module}
    assert not imported & {"chains", "sim_backend", "firmware_bridge"}


# ---- home() on a simulated arena --------------------------------------------------------------

TARGETS = [(0.475, 0.5, 0.0), (0.725, 0.5, math.pi)]     # thesis Fig. 4.9a start poses (hw_configs/example_lab)


def random_arena(seed):
    rng = np.random.default_rng(seed)
    sim = SimBackend(n_arenas=1, robots_per_arena=2, arena_size=(1.2, 1.0), seed=seed, physics_dt=1 / 60)
    sim.place(0, (rng.uniform(0.1, 0.4), rng.uniform(0.1, 0.9), rng.uniform(-math.pi, math.pi)))
    sim.place(1, (rng.uniform(0.8, 1.1), rng.uniform(0.1, 0.9), rng.uniform(-math.pi, math.pi)))
    return sim


def test_home_drives_tracked_e_pucks_from_random_poses_to_their_targets():
    # measured over seeds 0-7 (16 robots): all home, slowest 10.7 s of simulated time, worst true
    # final error 11.4 mm and 6.3 degrees (tolerances 10 mm / 5 degrees apply to the tracked pose)
    worst_distance = worst_heading = slowest = 0.0
    for seed in range(8):
        sim = random_arena(seed)
        world = TrackedSim(sim, [3, 7], seed=seed)
        world.advance(0.3)                                   # a few frames so the tracks exist
        results = home(world, world.get_pose, TARGETS, timeout=30.0)
        assert [r.status for r in results.values()] == [HOME, HOME], (seed, results)
        for distance, heading in true_errors(sim, TARGETS):
            worst_distance, worst_heading = max(worst_distance, distance), max(worst_heading, heading)
        slowest = max(slowest, *(r.elapsed_s for r in results.values()))
        assert np.all(sim.world.commands == 0.0)              # stopped on return
    print(f"16 robots home; slowest {slowest:.1f} s, worst true error {worst_distance * 1e3:.1f} mm, "
          f"{math.degrees(worst_heading):.1f} deg")
    assert worst_distance < P.resume_factor * P.position_tolerance_m
    assert worst_heading < 1.5 * P.heading_tolerance_rad
    assert slowest < 20.0


def test_home_with_true_poses():
    sim = random_arena(42)
    results = home(sim, lambda i: sim.poses()[i], TARGETS, timeout=30.0)
    assert all(r.status == HOME for r in results.values())
    assert all(d <= P.position_tolerance_m + 1e-6 and h <= 1.5 * P.heading_tolerance_rad
               for d, h in true_errors(sim, TARGETS))


class HideAfter:
    """A hand over robot ``robot``'s marker from ``t`` on."""

    def __init__(self, world, robot, marker, t):
        self.world, self.robot, self.marker, self.t = world, robot, marker, t

    def __call__(self, i):
        if self.world.time() >= self.t:
            self.world.hidden.add(self.marker)
        return self.world.get_pose(i)


def test_a_robot_whose_pose_is_lost_needs_a_hand():
    sim = random_arena(1)
    world = TrackedSim(sim, [3, 7], seed=1)
    world.advance(0.3)
    results = home(world, HideAfter(world, 1, 7, 1.0), TARGETS, timeout=30.0)
    lost = results["a0/r1"]
    assert (lost.status, lost.reason) == (NEEDS_A_HAND, "pose lost")
    assert 0.7 + 0.5 <= lost.elapsed_s <= 0.7 + 0.5 + 0.25      # hidden at t = 1.0 s (0.7 s in), lost 0.5 s later
    assert results["a0/r0"].status == HOME
    assert np.all(sim.world.commands == 0.0)


def test_an_unreachable_target_times_out_and_needs_a_hand():
    sim = random_arena(2)
    world = TrackedSim(sim, [3, 7], seed=2)
    world.advance(0.3)
    targets = [TARGETS[0], (1.19, 0.99, 0.0)]                   # the robot's centre cannot get into the corner
    results = home(world, world.get_pose, targets, timeout=8.0)
    assert results["a0/r0"].status == HOME
    stuck = results["a0/r1"]
    assert (stuck.status, stuck.reason) == (NEEDS_A_HAND, "timeout")
    assert stuck.elapsed_s == pytest.approx(8.0, abs=0.11) and stuck.distance_m > 0.03
    with pytest.raises(ValueError, match="one \\(x, y, heading\\) target per robot"):
        home(world, world.get_pose, targets[:1], timeout=1.0)
