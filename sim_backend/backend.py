"""SimBackend: simulated e-pucks behind the backend contract."""
from __future__ import annotations

from types import MappingProxyType

import numpy as np
from numba import njit

from controller import rng
from controller.backend import ADD_REMOVE, DETERMINISTIC, N_IR, PLACE, TRUE_POSES, Backend
from controller.epuck import EpuckGeometry

from . import ir
from .world import World


@njit(cache=True)
def _body_commands(speeds, forward, turn, commands):
    """EpuckGeometry.body_velocity of every robot's (left, right), into the world's (v, omega) commands."""
    for i in range(speeds.shape[0]):
        commands[i, 0] = (speeds[i, 0] + speeds[i, 1]) * forward
        commands[i, 1] = (speeds[i, 1] - speeds[i, 0]) * turn


class SimBackend(Backend):
    """``n_arenas`` independent arenas of ``robots_per_arena`` e-pucks in one pymunk world.

    Robot i lives in arena ``i // robots_per_arena``; its id is ``"a{arena}/r{m}"``.
    IR noise comes from one counter-based generator per arena, seeded from
    ``seed`` and the arena index, so an arena reads the same numbers alone or
    in a batch. Poses are in each arena's own frame.
    """

    name = "sim"
    capabilities = frozenset({PLACE, TRUE_POSES, DETERMINISTIC})
    unsupported = MappingProxyType({
        ADD_REMOVE: "a simulated world is built with a fixed set of robots per arena; "
                    "agents are replaced by swapping their neural state, and robots are moved with place()",
    })

    def __init__(self, n_arenas: int = 1, robots_per_arena: int = 2, arena_size=(1.0, 1.0), seed: int = 0,
                 arena_seeds=None, geometry: EpuckGeometry = EpuckGeometry(), physics_dt: float = 0.05,
                 robot_reflectance=1.0):
        """``robot_reflectance``: how each robot reflects the others' IR (sim_backend.ir.REFLECTANCE;
        a number, or one per robot): 1 reflects as a wall, 0.2 is a bare e-puck's clear shell."""
        self.world = World(n_arenas, robots_per_arena, arena_size, geometry, physics_dt)
        self.robot_reflectance = ir.reflectance_array(robot_reflectance, n_arenas, robots_per_arena)
        seeds = arena_seeds if arena_seeds is not None else [seed * 1_000_003 + k for k in range(n_arenas)]
        if len(seeds) != n_arenas:
            raise ValueError(f"arena_seeds must give {n_arenas} seeds")
        self._ir_rng = rng.new_state(seeds)
        self._ids = tuple(f"a{k}/r{m}" for k in range(n_arenas) for m in range(robots_per_arena))
        self._arena_sizes = np.tile(np.asarray(self.world.arena_size, dtype=np.float64), (n_arenas, 1))

    @property
    def robot_ids(self) -> tuple[str, ...]:
        return self._ids

    @property
    def geometry(self) -> EpuckGeometry:
        return self.world.geometry

    def read_proximity(self) -> np.ndarray:
        raw = ir.read_raw(self.world.poses(), self._arena_sizes, self.geometry.body_radius, self._ir_rng,
                          reflectance=self.robot_reflectance)
        return raw.reshape(self.n_robots, N_IR)

    def _apply_wheel_speeds(self, speeds: np.ndarray) -> None:
        _body_commands(speeds, *self.geometry.per_step, self.world.commands)

    def time(self) -> float:
        return self.world.time

    def advance(self, dt: float) -> None:
        self.world.advance(dt)

    def place(self, robot: int, pose) -> None:
        if not 0 <= robot < self.n_robots:
            raise IndexError(f"robot {robot} out of range (0..{self.n_robots - 1})")
        self.world.place(robot, pose)

    def poses(self) -> np.ndarray:
        return self.world.poses().reshape(self.n_robots, 3)
