"""e-puck body and drive constants (calibration parameters), with sources.

Sources (see shared reference epuck.md §1.4): body diameter 71 mm (Webots
model table; 70-74 mm across sources), wheel radius 20.5 mm (Webots), axle
53 mm (GCtronic driver; 51-56.85 mm across sources), mass 0.16 kg,
1000 motor steps per wheel revolution, speeds clamped to +-1000 steps/s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

STEPS_PER_REVOLUTION = 1000


@dataclass(frozen=True)
class EpuckGeometry:
    body_radius: float = 0.0355      # m
    wheel_radius: float = 0.0205     # m
    axle: float = 0.053              # m, distance between the wheels
    mass: float = 0.16               # kg
    max_force: float = 2.0           # N, traction limit of the drive (pushing, being pushed)
    max_torque: float = 0.05         # N m

    def __post_init__(self) -> None:
        for name in ("body_radius", "wheel_radius", "axle", "mass", "max_force", "max_torque"):
            if not getattr(self, name) > 0:
                raise ValueError(f"EpuckGeometry.{name} must be > 0")

    @property
    def metres_per_step(self) -> float:
        return 2.0 * math.pi * self.wheel_radius / STEPS_PER_REVOLUTION

    def body_velocity(self, left, right):
        """Wheel speeds (steps/s) -> forward speed (m/s) and turn rate (rad/s, CCW +)."""
        return (left + right) * (0.5 * self.metres_per_step), (right - left) * (self.metres_per_step / self.axle)
