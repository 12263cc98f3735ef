"""Perception between e-pucks (issue 12): the simulator's robot-to-robot IR, the three perception
sources of a lab robot, and calibrate --partner."""
from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from controller.proximity import DEFAULT_THRESHOLD
from firmware_bridge.calibrate import PARTNER_GAPS_M, sim_detection_gap
from firmware_bridge.cli import calibrate_partner, main
from firmware_bridge.config import load_robot
from firmware_bridge.emulators.emulated_world import EmulatedWorld
from firmware_bridge.emulators.emulator import Epuck1Emulator
from firmware_bridge.lab import open_lab
from firmware_bridge.perception import NOTHING, TrackedProximity, partner_gain, tof_counts
from sim_backend import ir
from sim_backend.backend import SimBackend

R = 0.0355
CONFIGS = Path(__file__).parent.parent / "hw_configs"


def head_on(gap: float):
    return np.array([[[0.5, 0.5, 0.0], [0.5 + 2 * R + gap, 0.5, math.pi]]])


# ---- the simulator -------------------------------------------------------------------------------
def test_a_clear_shell_reads_as_a_wall_five_times_farther():
    for gap in (0.005, 0.02, 0.04):
        wall = ir.ray_distances(head_on(gap), (2.0, 1.0), R)[0, 0]
        clear = ir.ray_distances(head_on(gap), (2.0, 1.0), R, reflectance=[[1.0, ir.REFLECTANCE["clear"]]])[0, 0]
        front = [0, 7]
        assert np.allclose(np.minimum(wall[front] / 0.2, np.inf)[wall[front] / 0.2 <= ir.MAX_RANGE_M],
                           clear[front][wall[front] / 0.2 <= ir.MAX_RANGE_M])
    # walls are not robots: a robot facing a wall reads the same whatever the robots' shells
    at_wall = np.array([[[1.96, 0.5, 0.0], [0.3, 0.5, 0.0]]])
    assert np.array_equal(ir.ray_distances(at_wall, (2.0, 1.0), R),
                          ir.ray_distances(at_wall, (2.0, 1.0), R, reflectance=0.2))


def test_the_simulator_detects_a_bare_epuck_only_at_contact():
    gap = sim_detection_gap()                                           # 40 mm, the partner reflecting as a wall
    assert 0.03 < gap < 0.05
    for reflectance, at, seen in ((1.0, gap - 0.005, True), (0.2, gap - 0.005, False), (0.2, 0.005, False),
                                  (0.2, 0.0, True)):
        sim = SimBackend(1, 2, (2.0, 1.0), robot_reflectance=[1.0, reflectance])
        sim.place(0, (0.5, 0.5, 0.0))
        sim.place(1, (0.5 + 2 * R + at, 0.5, math.pi))
        front = np.mean([sim.read_proximity()[0, [0, 7]].max() for _ in range(20)])
        assert (front > DEFAULT_THRESHOLD) == seen, (reflectance, at, front)
    with pytest.raises(ValueError, match="reflectance"):
        SimBackend(1, 2, robot_reflectance=[1.0, 0.0])


# ---- the three perception sources ---------------------------------------------------------------------
def test_tracked_proximity_is_the_simulators_geometry_on_tracked_poses():
    tracked = TrackedProximity(2, (2.0, 1.0), clock=lambda: 10.05)
    poses = head_on(0.02)[0]
    assert tracked.counts(0).tolist() == [NOTHING] * 8 and tracked.unknown == 1   # not tracked yet
    tracked.update(0, 10.0, poses[0])
    tracked.update(1, 10.0, poses[1])
    tracked.update(1, 9.0, (0.1, 0.1, 0.0))                                        # older: ignored
    expect = ir.raw_from_distance(ir.ray_distances(poses[None], (2.0, 1.0), R)[0, 0], 0.0)
    assert np.allclose(tracked.counts(0), expect) and expect[[0, 7]].max() > DEFAULT_THRESHOLD
    assert tracked.latency_summary()["median_s"] == pytest.approx(0.05)


def test_tof_counts_put_the_front_pair_on_the_simulators_table():
    near, far = tof_counts(20), tof_counts(8190)
    assert near[0] == near[7] == pytest.approx(float(ir.raw_from_distance(0.02, 0.0)))
    assert near[1:7].tolist() == [NOTHING] * 6 and far.tolist() == [NOTHING] * 8
    assert partner_gain(None) == 1.0 and partner_gain(19) == pytest.approx(DEFAULT_THRESHOLD / 19)


def test_the_tof_lab_sees_a_bare_partner_its_ir_does_not():
    with open_lab(CONFIGS / "emulated_lab_tof" / "lab.toml") as tof_lab:
        world = tof_lab.emulated_world
        world.place(0, (1.0, 1.0, 0.0))
        world.place(1, (1.0 + 2 * R + 0.02, 1.0, math.pi))               # 2 cm ahead, a clear shell
        rows = tof_lab.read_proximity()
        assert rows[0, [0, 7]].min() > DEFAULT_THRESHOLD                  # ToF: the partner is there
        raw = world.proximity(0)
        assert raw[[0, 7]].max() < DEFAULT_THRESHOLD                      # its IR alone would miss it


def test_tof_needs_an_epuck2_on_binary(tmp_path):
    from firmware_bridge.backend import HardwareBackend
    emu = Epuck1Emulator(model="e-puck1")
    try:
        with pytest.raises(ValueError, match="perception 'tof' needs e-puck2s"):
            HardwareBackend([emu.port], perception=["tof"], watchdog_s=None)
    finally:
        emu.stop()


# ---- calibrate --partner ----------------------------------------------------------------------------
@pytest.fixture
def partner_rig(tmp_path):
    """A robot file, an emulated robot 0 and its partner (robot 1, no link) in one world."""
    def make(shell: str):
        world = EmulatedWorld(2, (1.0, 1.0), [(0.3, 0.5, 0.0), (0.9, 0.9, 0.0)], seed=5,
                              reflectance=[1.0, ir.REFLECTANCE[shell]])
        emu = Epuck1Emulator(seed=5, world=world, robot=0)
        path = tmp_path / f"{shell}.toml"
        shutil.copy(CONFIGS / "emulated_lab_ir" / "robots" / "emu-0.toml", path)
        made.append(emu)

        def place(gap):
            world.place(1, (0.9, 0.9, 0.0) if gap is None else (0.3 + 2 * R + gap, 0.5, math.pi))
        return path, emu, place
    made = []
    yield make
    for emu in made:
        emu.stop()


def test_calibrate_partner_with_a_reflective_partner_writes_the_curve_and_threshold(partner_rig):
    path, emu, place = partner_rig("skirt")
    result = calibrate_partner(str(path), emu.port, 5, 1.0, "binary", place=place)
    robot = load_robot(path)
    assert robot.ir_partner_curve[0][0] == 0.0 and len(robot.ir_partner_curve) == 10
    counts = [c for _, c in robot.ir_partner_curve]
    assert counts[0] > 1000 and counts[0] > counts[4] > counts[-1]      # falls off with the gap
    # the sim partner reads the controller's threshold at the detection gap: this robot reads as much
    assert 80 < robot.ir_partner_threshold < 110 and result["ir_partner_threshold"] == robot.ir_partner_threshold
    assert "axle_m = 0.053" in path.read_text()                             # the rest kept


def test_calibrate_partner_refuses_a_threshold_for_a_clear_shell(partner_rig, capsys, monkeypatch):
    path, emu, place = partner_rig("clear")
    gaps = iter([None, *sorted(PARTNER_GAPS_M), None])
    monkeypatch.setattr("builtins.input", lambda prompt: place(next(gaps)))
    assert main(["calibrate", "--config", str(path), "--port", emu.port, "--partner", "--samples", "5"]) == 1
    out, err = capsys.readouterr()
    assert json.loads(out)["ir_partner_threshold"] is None
    assert err.count("\n") == 1 and "within the noise" in err and "tracker" in err
    robot = load_robot(path)
    assert robot.ir_partner_curve is not None and robot.ir_partner_threshold is None


def test_a_stale_tracked_pose_is_counted_and_reckoned_for_half_a_second_at_most():
    now = [10.0]
    tracked = TrackedProximity(2, (2.0, 1.0), clock=lambda: now[0])
    for i, pose in enumerate(head_on(0.3)[0]):                        # 30 cm apart
        tracked.update(i, 10.0, pose)
    forward = np.array([[1000.0, 1000.0], [0.0, 0.0]])                # robot 0 drives at 12.9 cm/s
    assert tracked.counts(0, forward)[[0, 7]].max() < DEFAULT_THRESHOLD and tracked.stale == 0
    now[0] = 13.0                                                      # the tracker lost it for 3 s
    assert tracked.counts(0, forward)[[0, 7]].max() < DEFAULT_THRESHOLD   # 6.5 cm reckoned, not 39 cm
    assert tracked.stale == 1 and tracked.latency_summary()["stale"] == 1


def test_tracked_poses_are_advanced_by_the_commanded_speeds():
    now = [10.1]
    tracked = TrackedProximity(2, (2.0, 1.0), clock=lambda: now[0])
    poses = head_on(0.06)[0]                                           # 6 cm apart: out of detection
    for i, pose in enumerate(poses):
        tracked.update(i, 10.0, pose)
    still = tracked.counts(0, np.zeros((2, 2)))
    assert np.allclose(still, tracked.counts(0))                        # standing still: as tracked
    closing = tracked.counts(0, np.array([[1000.0, 1000.0], [1000.0, 1000.0]]))   # 0.1 s at 12.9 cm/s each
    assert closing[[0, 7]].max() > DEFAULT_THRESHOLD > still[[0, 7]].max()
    turned = tracked._advanced(np.array([[0.0, 0.0, 0.0]]), np.array([[-500.0, 500.0]]), np.array([0.1]))
    assert turned[0, :2] == pytest.approx([0.0, 0.0], abs=1e-12) and turned[0, 2] > 0



def _spin_then_ahead(noise, seed):
    """A robot turning on the spot for 0.1 s, then driving straight, tracked at 30 fps with ``noise``
    (x, y, heading std); returns (smoothed pose, newest pose reckoned, true pose) at t = 0.25 s."""
    now = [0.0]
    tracked = TrackedProximity(1, (2.0, 2.0), clock=lambda: now[0])
    spin, ahead = np.array([[-300.0, 300.0]]), np.array([[600.0, 600.0]])
    tracked.command(spin)
    now[0] = 0.1
    tracked.command(ahead)
    rng = np.random.default_rng(seed)

    def exact(t):
        turned = tracked._advanced(np.array([[1.0, 1.0, 0.0]]), spin, np.array([min(t, 0.1)]))
        return tracked._advanced(turned, ahead, np.array([max(t - 0.1, 0.0)]))[0]
    for t in np.arange(0.0, 0.2001, 1 / 30):
        tracked.update(0, t, exact(t) + rng.normal(0, noise))
    now[0] = 0.25
    last_t, last_pose = tracked._recent[0][-1]
    newest = tracked._advanced(last_pose[None], ahead, np.array([now[0] - last_t]))[0]
    return tracked.poses_now()[0], newest, exact(now[0])


def test_with_a_command_history_recent_poses_are_reckoned_through_each_command_and_averaged():
    smoothed, _, truth = _spin_then_ahead([0.0, 0.0, 0.0], 0)       # exact poses: exactly the true pose
    assert smoothed == pytest.approx(truth, abs=1e-9) and truth[2] > 0.1 and truth[0] > 1.01
    errors = np.array([[np.linalg.norm(s[:2] - t[:2]), np.linalg.norm(n[:2] - t[:2])]
                       for s, n, t in (_spin_then_ahead([0.002, 0.002, 0.05], seed) for seed in range(100))])
    rms_smoothed, rms_newest = np.sqrt((errors ** 2).mean(axis=0))
    assert rms_smoothed < 0.6 * rms_newest                             # 7 frames averaged: about 1/sqrt(7)


def test_a_restarted_robot_is_seen_at_its_new_pose_only():
    """After ``restart`` (a robot moved by hand, or teleported by a simulation's episode reset) the
    poses from before the move no longer count: here the partner was touching the robot's front
    and has been moved away, and the command history would otherwise average it back in."""
    clock = [0.0]
    tracked = TrackedProximity(2, (2.0, 2.0), clock=lambda: clock[0])
    tracked.command(np.zeros((2, 2)))
    for k in range(6):                                   # 0.2 s of frames: the partner right ahead
        clock[0] = k / 30
        tracked.update(0, clock[0], (1.0, 1.0, 0.0))
        tracked.update(1, clock[0], (1.08, 1.0, math.pi))
    assert tracked.counts(0).max() > 4 * NOTHING            # the front pair sees the partner 2 cm away
    tracked.restart(1, clock[0], (1.5, 1.0, math.pi))
    assert np.all(tracked.counts(0) == NOTHING)
