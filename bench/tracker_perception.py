"""What `tracker` perception costs pair learning, in the in-process simulator.

    python bench/tracker_perception.py                      # 30 learner-R-expert pairs x 3 min per variant
    python bench/tracker_perception.py --runs 10 --variants base,history

The lab dry run's `tracker` robots see IR computed from tracked poses (firmware_bridge.perception).
Here the same chain runs inside the simulator, without the bus or a loaded machine: the simulated
overhead camera (sim_backend.overhead_camera: 30 fps, 50 ms latency, 2 mm / 0.05 rad noise,
dropouts, outliers) -> the tracker's Kalman filter (firmware_bridge.tracker) -> TrackedProximity.
Variants: ``base`` (the simulator's own IR, physics at 10 ms as in bench/lab_effects.py),
``last_command`` (the newest filtered pose advanced by the last commanded speeds: tracker
perception before the command history), ``history`` (the recent poses reckoned through the
command history and averaged: what the lab node does now), and ``perfect_camera`` (``history``
with a noise-free camera that sees every frame). The ``_homed`` variants restart the chain at each
episode's start poses (``TrackedSim.place``), as the lab's homing does: without it the first
frames of every episode show the previous episode's poses. ``true_poses_homed`` bypasses the
filter (the camera's true poses at capture time, as late as the frames); ``history_homed_lab_age``
delays the camera to 90 ms, so that the poses are as old as the lab dry run's (0.12 s median).
Evidence for docs/reproduction.md,
"Perception between e-pucks". A script, not a test.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from lab_effects import PHYSICS_DT_S, LabLikeSim, figures, parsed_args  # noqa: E402

from chains.pair import PairConfig  # noqa: E402
from firmware_bridge.perception import TrackedProximity  # noqa: E402
from firmware_bridge.tracker import LOST, PoseTracker, Track  # noqa: E402
from sim_backend.backend import SimBackend  # noqa: E402
from sim_backend.overhead_camera import CameraParams, OverheadCamera  # noqa: E402

ROBOTS = ("r0", "r1")


class TrackedSim(SimBackend):
    """Pairs whose IR comes from the camera -> tracker -> TrackedProximity chain (one per arena)."""

    def __init__(self, seeds, arena_size, history: bool = True, camera: CameraParams = CameraParams(),
                 homed: bool = False, filtered: bool = True):
        super().__init__(n_arenas=len(seeds), robots_per_arena=2, arena_size=arena_size, arena_seeds=list(seeds),
                         physics_dt=PHYSICS_DT_S)
        self.history, self.homed, self.filtered = history, homed, filtered
        self.cameras = [OverheadCamera([0, 1], camera, seed=s) for s in seeds]
        self.trackers = [PoseTracker(dict(enumerate(ROBOTS))) for _ in seeds]
        self.tracked = [TrackedProximity(2, arena_size, clock=self.time) for _ in seeds]
        self.commanded = np.zeros((self.n_robots, 2))

    def _apply_wheel_speeds(self, speeds):
        self.commanded = np.array(speeds, dtype=np.float64)
        super()._apply_wheel_speeds(speeds)
        if self.history:
            for k, tracked in enumerate(self.tracked):
                tracked.command(self.commanded[2 * k:2 * k + 2])

    def advance(self, dt):
        for _ in range(int(round(dt / PHYSICS_DT_S))):
            super().advance(PHYSICS_DT_S)
            now, poses = self.time(), super().poses()
            for k, (camera, tracker) in enumerate(zip(self.cameras, self.trackers)):
                for frame in camera.step(now, poses[2 * k:2 * k + 2]):
                    tracker.update(frame.detections)
                    for m, pose in enumerate(tracker.poses(frame.t)[r] for r in ROBOTS):
                        if pose.status != LOST:
                            self.tracked[k].update(m, frame.t, pose.pose if self.filtered else frame.truth[m])

    def place(self, robot, pose):
        """An episode reset teleports the robot. ``homed``: its perception chain then starts afresh at
        the new pose, as in a lab, where homing drives the robot to its start pose under the camera
        and it stands there, tracked, before the episode begins. Without it the tracker and the
        command history still hold the previous episode's poses for the first frames."""
        super().place(robot, pose)
        if self.homed:
            k, m = divmod(robot, 2)
            tracker, t = self.trackers[k], self.time()
            tracker.tracks[m] = Track(tracker.params)
            tracker.tracks[m].offer(t, [tuple(pose)])
            self.tracked[k].restart(m, t, pose)

    def read_proximity(self):
        return np.concatenate([tracked.counts_many([0, 1], None if self.history else self.commanded[2 * k:2 * k + 2])
                               for k, tracked in enumerate(self.tracked)])


PERFECT = CameraParams(position_noise_m=0.0, heading_noise_rad=0.0, dropout_probability=0.0, outlier_probability=0.0)
VARIANTS = {
    "base": None,
    "last_command": {"history": False},
    "history": {"history": True},
    "perfect_camera": {"history": True, "camera": PERFECT},
    "history_homed": {"history": True, "homed": True},
    "last_command_homed": {"history": False, "homed": True},
    "true_poses_homed": {"history": True, "homed": True, "filtered": False},
    "history_homed_lab_age": {"history": True, "homed": True, "camera": CameraParams(latency_s=0.09)},
}


def measure(seeds, variant, t_learn_s: float) -> dict:
    config = PairConfig(t_learn_s=t_learn_s)
    world = (LabLikeSim(seeds, config.arena_size) if variant is None
             else TrackedSim(seeds, config.arena_size, **variant))
    return figures(seeds, world, config)


def main() -> None:
    args, seeds = parsed_args(__doc__, 30, 3.0, "variants", VARIANTS)
    print(f"| IR source ({args.runs} pairs x {args.t_learn_min:g} min, seeds {seeds[0]}-{seeds[-1]}) "
          "| mean final success | sd | dance ticks | crashes |")
    print("|---|---|---|---|---|")
    for name in args.variants.split(","):
        r = measure(seeds, VARIANTS[name], 60 * args.t_learn_min)
        print(f"| {name} | {r['mean']:.3f} | {r['sd']:.3f} | {r['dance_ticks']:,} | {r['crashes']:,} |", flush=True)


if __name__ == "__main__":
    main()
