"""The backend contract: how a controller sees a set of e-puck robots.

A backend is sensors in, wheel speeds out, and a clock, for ``n`` robots at
once (arrays are shaped ``(robots, ...)``, robot order = ``robot_ids``):

* ``read_proximity()`` -> ``(n, 8)`` int32: the 8 IR proximity values as raw
  counts, exactly as the e-puck firmware reports them (ps0 front-right,
  clockwise to ps7 front-left; larger = closer; 0..4095).
* ``set_wheel_speeds(speeds)``: ``(n, 2)`` (left, right) in motor steps/s,
  rounded to whole steps/s (the firmware takes integers) and clipped to +-1000
  (1000 steps = one wheel turn). Non-finite values or a wrong shape raise
  ValueError and change nothing.
* ``time()`` and ``advance(dt)``: the backend's clock in seconds, and letting
  ``dt`` seconds pass with the current wheel speeds (a simulator steps its
  physics; real robots wait on the wall clock).

Optional features are declared, never assumed: ``capabilities`` lists what a
backend can do beyond the core, ``unsupported`` maps each optional feature it
cannot do to the reason; calling one raises NotSupported with that reason.
Every backend runs the same conformance suite (``controller.conformance``).
"""
from __future__ import annotations

import abc
import math
from types import MappingProxyType

import numpy as np
from numba import njit

from .epuck import IR_MAX_RAW, MAX_WHEEL_SPEED, N_IR   # noqa: F401 (part of the contract)

PLACE = "place"              # place(robot, pose): put a robot at a pose
TRUE_POSES = "true_poses"    # poses(): ground-truth poses (simulators)
ADD_REMOVE = "add_remove"    # add_robot()/remove_robot()
DETERMINISTIC = "deterministic"  # same seed and calls -> bit-identical readings
OPTIONAL_FEATURES = (PLACE, TRUE_POSES, ADD_REMOVE, DETERMINISTIC)


@njit(cache=True)
def _whole_and_clipped(speeds, limit) -> bool:
    """``speeds`` rounded (half to even, as np.rint) and clipped to +-limit, in place; False if one is not finite."""
    for i in range(speeds.shape[0]):
        for j in range(speeds.shape[1]):
            v = speeds[i, j]
            if not math.isfinite(v):
                return False
            speeds[i, j] = min(max(np.rint(v), -limit), limit)
    return True


class NotSupported(NotImplementedError):
    """An optional backend feature this backend does not have."""


class Backend(abc.ABC):
    name = "abstract"
    capabilities: frozenset = frozenset()
    unsupported = MappingProxyType({})

    # ---- core -----------------------------------------------------------------
    @property
    @abc.abstractmethod
    def robot_ids(self) -> tuple[str, ...]:
        """Stable identifiers, one per robot, in array order."""

    @abc.abstractmethod
    def read_proximity(self) -> np.ndarray:
        """(n, 8) int32 raw IR proximity counts."""

    def set_wheel_speeds(self, speeds) -> None:
        self._apply_wheel_speeds(self.validate_speeds(speeds))

    @abc.abstractmethod
    def _apply_wheel_speeds(self, speeds: np.ndarray) -> None:
        """Hook: ``speeds`` is already validated and clipped, (n, 2) float64."""

    @abc.abstractmethod
    def time(self) -> float:
        """Seconds on this backend's clock."""

    @abc.abstractmethod
    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds pass on this backend's clock."""

    def stop(self) -> None:
        """Command zero speed to every robot."""
        self.set_wheel_speeds(np.zeros((self.n_robots, 2)))

    def close(self) -> None:
        """Stop the robots and release resources; safe to call twice."""
        self.stop()

    # ---- optional -------------------------------------------------------------
    def place(self, robot: int, pose) -> None:
        """Put robot ``robot`` at ``pose = (x, y, heading)`` (metres, radians)."""
        raise self.not_supported(PLACE)

    def poses(self) -> np.ndarray:
        """(n, 3) ground-truth (x, y, heading) of every robot."""
        raise self.not_supported(TRUE_POSES)

    def add_robot(self, pose, **kwargs) -> int:
        raise self.not_supported(ADD_REMOVE)

    def remove_robot(self, robot: int) -> None:
        raise self.not_supported(ADD_REMOVE)

    # ---- shared behaviour -----------------------------------------------------
    @property
    def n_robots(self) -> int:
        return len(self.robot_ids)

    def supports(self, feature: str) -> bool:
        return feature in self.capabilities

    def not_supported(self, feature: str) -> NotSupported:
        reason = self.unsupported.get(feature, "not declared by this backend")
        return NotSupported(f"{self.name} backend: {feature} is not supported: {reason}")

    def validate_speeds(self, speeds) -> np.ndarray:
        # a fresh C-ordered copy, rounded and clipped in place: the caller's array is untouched, and one compiled
        # form of the kernel serves every caller (a read-only or strided array would compile another: a
        # second-long stall in a running robot node)
        speeds = np.array(speeds, dtype=np.float64, order="C")
        if speeds.shape != (self.n_robots, 2):
            raise ValueError(f"wheel speeds must have shape ({self.n_robots}, 2), got {speeds.shape}")
        if not _whole_and_clipped(speeds, float(MAX_WHEEL_SPEED)):
            raise ValueError("wheel speeds must be finite")
        return speeds

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
