"""One simulated world for several emulated e-pucks, on a (scaled) wall clock.

Emulated robots of one lab must see and bump into each other, so their firmware emulators
(firmware_bridge.emulators.emulator) drive robots of one shared simulator. The world catches up with the
wall clock whenever an emulator touches it; ``clock_scale`` > 1 runs it that many times faster
than real time (a dry run of a lab experiment need not take hours). The true poses are there
for the simulated overhead camera, never for the experiment.
"""
from __future__ import annotations

import threading
import time

import numpy as np

from sim_backend import ir
from sim_backend.backend import SimBackend


# The world is stepped to the clock whenever a robot is read or commanded, so a reading is up to
# one physics step old and a command lands up to one step early: with the simulator's 50 ms step
# that is as much sensorimotor latency as the whole bus adds at 5x; 10 ms keeps it small.
PHYSICS_DT_S = 0.01


class EmulatedWorld:
    def __init__(self, n_robots: int, arena_size=(1.0, 1.0), start_poses=None, seed: int = 0,
                 clock_scale: float = 1.0, reflectance=1.0):
        if not clock_scale > 0:
            raise ValueError(f"clock_scale must be > 0, got {clock_scale!r}")
        self.sim = SimBackend(n_arenas=1, robots_per_arena=n_robots, arena_size=tuple(arena_size), seed=seed,
                              physics_dt=PHYSICS_DT_S, robot_reflectance=reflectance)
        w, h = arena_size
        poses = start_poses or [((i + 1) * w / (n_robots + 1), h / 2, 0.0) for i in range(n_robots)]
        for i, pose in enumerate(poses):
            self.sim.place(i, pose)
        self.n_robots, self.clock_scale = n_robots, float(clock_scale)
        self._speeds = np.zeros((n_robots, 2))
        self._lock = threading.RLock()
        self._t0 = time.monotonic()

    def now(self) -> float:
        """The world's clock: scaled wall time since it was made."""
        return (time.monotonic() - self._t0) * self.clock_scale

    def catch_up(self) -> float:
        """Advance the physics to the clock; the world time after it."""
        with self._lock:
            dt = self.sim.world.physics_dt
            target = self.now()
            while self.sim.time() + dt <= target:
                self.sim.advance(dt)
            return self.sim.time()

    def set_speeds(self, robot: int, left: float, right: float) -> None:
        with self._lock:
            self.catch_up()
            self._speeds[robot] = (left, right)
            self.sim.set_wheel_speeds(self._speeds)

    def proximity(self, robot: int) -> np.ndarray:
        with self._lock:
            self.catch_up()
            return self.sim.read_proximity()[robot]

    def tof_mm(self, robot: int) -> int:
        """The front time-of-flight reading (mm); out of range reads 8190, as the VL53L0X API does."""
        with self._lock:
            self.catch_up()
            d = ir.front_distance(self.sim.poses()[None], self.sim.world.arena_size,
                                  self.sim.geometry.body_radius)[0, robot]
        return 8190 if not np.isfinite(d) else int(round(d * 1000))

    def poses(self) -> tuple[float, np.ndarray]:
        """(world time, true poses (n, 3)) after catching up."""
        with self._lock:
            return self.catch_up(), self.sim.poses()

    def place(self, robot: int, pose) -> None:
        with self._lock:
            self.sim.place(robot, pose)
