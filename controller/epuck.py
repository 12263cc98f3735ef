"""The e-puck, stated once: body, drive, speed limits and sensor geometry, with sources.

Every part of the toolkit that needs a number about the robot reads it here: the simulator
(sim_backend: body, wheels, IR rays), the behaviours and homing (wheel geometry, speed limit),
the observer (body radius), the backend contract (speed limit, IR range), the firmware bridge
and its emulators (speed limits per model, calibration defaults). Sources are the sections of
the shared reference epuck.md named below, which cite the firmware and model files themselves.

Where sources disagree (wheel 40-41 mm, axle 51-56.85 mm, body 70-74 mm) the value here is a
nominal one; the wheel radius and axle are calibration parameters of a real robot
(``[calibration]`` in hw_configs/*/robots/*.toml).

Compiled (numba) functions must take these numbers as arguments, not read them as globals: numba's
on-disk cache keeps another module's globals as they were when it compiled (Numba docs, "Notes on
Caching", limitations), so an edit here would not reach them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np


def frozen_array(values) -> np.ndarray:
    a = np.array(values, dtype=np.float64)
    a.setflags(write=False)
    return a


# ---- body and drive (epuck.md §1.4 "Motors / kinematics") -------------------------------------
BODY_RADIUS_M = 0.0355      # Webots docs/guide/epuck.md model table "Diameter 71 mm"
WHEEL_RADIUS_M = 0.0205     # Webots docs/guide/epuck.md "Wheel radius 20.5 mm"
AXLE_M = 0.053              # gctronic/epuck_driver_cpp WHEEL_SEPARATION 5.3 (cm)
MASS_KG = 0.16              # Webots docs/guide/epuck.md model table "Weight 0.16 kg"
# 20 steps per motor revolution x 50:1 gear (Webots docs/guide/epuck.md); epuck_driver_cpp
# "a complete turn is 1000 steps"; Webots E-puck.proto PositionSensor resolution (2*pi)/1000
STEPS_PER_REVOLUTION = 1000

# ---- speed limits, steps/s --------------------------------------------------------------------
# e-puck1: gctronic/e-puck-library library/motor_led/advance_one_timer/e_motors.c, "motor_speed
# from -1000 to 1000", clamped there (epuck.md §1.4); e-puck2: e-puck2/e-puck2_main-processor
# src/motors.h "#define MOTOR_SPEED_LIMIT 1100 // [step/s]", clamped in src/motors.c (epuck.md §2.1).
MOTOR_SPEED_LIMIT = MappingProxyType({"e-puck1": 1000, "e-puck2": 1100})
# The backend contract commands every model within the smaller limit, so that one wheel command
# means one motion on either robot and in the simulator (about 0.129 m/s).
MAX_WHEEL_SPEED = float(min(MOTOR_SPEED_LIMIT.values()))

# ---- IR proximity sensors (epuck.md §1.5) -----------------------------------------------------
N_IR = 8                    # ps0 front-right, clockwise to ps7 front-left
IR_MAX_RAW = 4095           # 12-bit ADC (gctronic/e-puck-library library/a_d/advance_ad_scan/e_prox.c)
# cyberbotics/webots projects/robots/gctronic/e-puck/protos/E-puck.proto, DEF EPUCK_PS0..PS7
# translations (metres, robot frame: x forward, y left)
IR_POSITIONS_M = frozen_array([
    (0.030, -0.010), (0.022, -0.025), (0.000, -0.031), (-0.030, -0.015),
    (-0.030, 0.015), (0.000, 0.031), (0.022, 0.025), (0.030, 0.010)])
# headings derived from the same proto's rotations (radians CCW from forward; epuck.md §1.5 table)
IR_HEADINGS_RAD = frozen_array(np.deg2rad([-17.2, -45.9, -90.0, -151.5, 151.2, 90.0, 45.8, 17.1]))
# e-puck2's VL53L0X time-of-flight sensor looks straight ahead from the front of the body; no
# source gives its exact position, so it sits at the front edge
TOF_POSITION_M = frozen_array([(0.035, 0.0)])

assert IR_POSITIONS_M.shape == (N_IR, 2) and IR_HEADINGS_RAD.shape == (N_IR,)


def metres_per_step(wheel_radius: float = WHEEL_RADIUS_M) -> float:
    """Distance a wheel of ``wheel_radius`` rolls per motor step."""
    return 2.0 * math.pi * wheel_radius / STEPS_PER_REVOLUTION


@dataclass(frozen=True)
class EpuckGeometry:
    """The body and drive as calibration parameters (defaults: the nominal robot above).

    ``max_force`` and ``max_torque`` are the simulator's traction limits of the drive (pushing,
    being pushed): model parameters, not measurements.
    """
    body_radius: float = BODY_RADIUS_M      # m
    wheel_radius: float = WHEEL_RADIUS_M    # m
    axle: float = AXLE_M                    # m, distance between the wheels
    mass: float = MASS_KG                   # kg
    max_force: float = 2.0                  # N
    max_torque: float = 0.05                # N m

    def __post_init__(self) -> None:
        for name in ("body_radius", "wheel_radius", "axle", "mass", "max_force", "max_torque"):
            if not getattr(self, name) > 0:
                raise ValueError(f"EpuckGeometry.{name} must be > 0")

    @property
    def metres_per_step(self) -> float:
        return metres_per_step(self.wheel_radius)

    @property
    def per_step(self) -> tuple[float, float]:
        """(m/s of forward speed per step/s of left + right, rad/s of turn per step/s of right - left): the
        factors of body_velocity, for compiled kernels that apply it themselves."""
        return 0.5 * self.metres_per_step, self.metres_per_step / self.axle

    def body_velocity(self, left, right):
        """Wheel speeds (steps/s) -> forward speed (m/s) and turn rate (rad/s, CCW +)."""
        forward, turn = self.per_step
        return (left + right) * forward, (right - left) * turn
