"""Lab and robot configuration files (hw_configs/*.toml), validated with errors that name file and key."""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

MODELS = ("e-puck1", "e-puck2")
TRANSPORTS = ("serial", "can")
PERCEPTIONS = ("ir", "tof", "tracker")     # where a robot's proximity input comes from (firmware_bridge.perception)
SHELLS = ("clear", "skirt")                # what the robot shows the others' IR (sim_backend.ir.REFLECTANCE)


class ConfigError(ValueError):
    """A configuration file that is missing, unreadable or invalid; the message names file and key."""


@dataclass(frozen=True)
class RobotConfig:
    path: Path
    id: str
    model: str
    marker_id: int
    transport: str
    port: str                     # serial port / pyserial URL, "emulated", or the CAN channel
    wheel_radius_m: float
    axle_m: float
    ir_baseline: tuple | None     # 8 counts read with nothing in range (calibrate); None: not calibrated
    perception: str = "ir"        # [perception] source
    shell: str = "clear"          # [perception] shell
    ir_partner_curve: tuple | None = None     # ((gap_m, counts), ...) from calibrate --partner
    ir_partner_threshold: int | None = None   # counts at the simulator's detection gap (calibrate --partner)

    @property
    def ir_offsets(self) -> tuple:
        """Former name of ir_baseline (zeros when not calibrated)."""
        return self.ir_baseline or (0,) * 8


@dataclass(frozen=True)
class LabConfig:
    path: Path
    name: str
    arena_size_m: tuple
    corners_px: tuple
    start_poses: tuple            # ((x, y, heading_rad), ...)
    zenoh_mode: str
    zenoh_connect: tuple
    robots: tuple                 # RobotConfig, ...


class _Reader:
    def __init__(self, path: Path):
        self.path = path
        try:
            self.data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise ConfigError(f"{path}: file not found") from None
        except (OSError, UnicodeDecodeError, ValueError) as exc:   # ValueError: e.g. a NUL in the path
            if isinstance(exc, tomllib.TOMLDecodeError):
                raise ConfigError(f"{path}: not valid TOML: {exc}") from None
            raise ConfigError(f"{path}: cannot read: {exc}") from None
        except RecursionError:
            raise ConfigError(f"{path}: not valid TOML: nested too deeply") from None

    def fail(self, key: str, why: str) -> ConfigError:
        return ConfigError(f"{self.path}: {key}: {why}")

    def get(self, key: str, kind, default=...):
        node = self.data
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                if default is not ...:
                    return default
                raise self.fail(key, "missing")
            node = node[part]
        if kind is float and isinstance(node, int) and not isinstance(node, bool):
            node = float(node)
        if not isinstance(node, kind) or isinstance(node, bool) and kind is not bool:
            raise self.fail(key, f"must be {kind.__name__}, got {type(node).__name__} {node!r}")
        return node

    def number(self, key: str, lo: float, hi: float, default=...) -> float:
        value = self.get(key, float, default)
        if not (math.isfinite(value) and lo < value < hi):
            raise self.fail(key, f"must be between {lo} and {hi}, got {value!r}")
        return value

    def choice(self, key: str, options, default=...) -> str:
        value = self.get(key, str, default)
        if value not in options:
            raise self.fail(key, f"must be one of {', '.join(options)}, got {value!r}")
        return value


    def counts(self, key: str, n: int = 8):
        """None when absent, else a tuple of n integers in 0..4095 (raw IR counts)."""
        values = self.get(key, list, None)
        if values is None:
            return None
        if len(values) != n or not all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 4095
                                       for v in values):
            raise self.fail(key, f"must be {n} integers in 0..4095, got {values!r}")
        return tuple(values)


def load_robot(path) -> RobotConfig:
    r = _Reader(Path(path))
    if r.get("calibration.ir_offsets", list, None) is not None:
        raise r.fail("calibration.ir_offsets", "renamed to calibration.ir_baseline "
                     "(rerun python -m firmware_bridge calibrate, or rename the key)")
    baseline = r.counts("calibration.ir_baseline")
    marker = r.get("robot.marker_id", int)
    if marker < 0:
        raise r.fail("robot.marker_id", f"must be >= 0, got {marker}")
    robot_id = r.get("robot.id", str)
    if not robot_id or "/" in robot_id:
        raise r.fail("robot.id", f"must be a non-empty name without '/', got {robot_id!r}")
    curve = r.get("calibration.ir_partner_curve", list, None)
    if curve is not None and (len(curve) < 2 or not all(
            isinstance(c, list) and len(c) == 2 and all(_is_number(v) for v in c) and 0 <= c[0] < 1 and 0 <= c[1] <= 4095
            for c in curve)):
        raise r.fail("calibration.ir_partner_curve", f"must be at least 2 [gap_m, counts] pairs, gap 0..1 m, "
                     f"counts 0..4095, got {curve!r}")
    threshold = r.get("calibration.ir_partner_threshold", int, None)
    if threshold is not None and not 0 < threshold <= 4095:
        raise r.fail("calibration.ir_partner_threshold", f"must be 1..4095, got {threshold}")
    return RobotConfig(
        path=r.path, id=robot_id, model=r.choice("robot.model", MODELS), marker_id=marker,
        transport=r.choice("transport.kind", TRANSPORTS), port=r.get("transport.port", str),
        wheel_radius_m=r.number("calibration.wheel_radius_m", 0.01, 0.03, 0.0205),
        axle_m=r.number("calibration.axle_m", 0.03, 0.08, 0.053), ir_baseline=baseline,
        perception=r.choice("perception.source", PERCEPTIONS, "ir"), shell=r.choice("perception.shell", SHELLS, "clear"),
        ir_partner_curve=None if curve is None else tuple((float(g), float(c)) for g, c in curve),
        ir_partner_threshold=threshold)


def load_lab(path) -> LabConfig:
    r = _Reader(Path(path))
    width = r.number("arena.width_m", 0.2, 20.0)
    height = r.number("arena.height_m", 0.2, 20.0)
    corners = r.get("arena.corners_px", list, [])
    if corners and (len(corners) != 4 or not all(
            isinstance(c, list) and len(c) == 2 and all(_is_number(v) for v in c) for c in corners)):
        raise r.fail("arena.corners_px", "must be 4 [x, y] pixel pairs (the arena's corners in the camera image)")
    poses = []
    for i, pose in enumerate(r.get("start_poses", list, [])):
        key = f"start_poses[{i}]"
        if not isinstance(pose, dict) or set(pose) != {"x", "y", "heading_deg"}:
            raise r.fail(key, "must be a table with x, y and heading_deg")
        x, y, h = pose["x"], pose["y"], pose["heading_deg"]
        if not all(_is_number(v) and math.isfinite(v) for v in (x, y, h)):
            raise r.fail(key, f"x, y and heading_deg must be numbers, got {pose!r}")
        if not (0 < x < width and 0 < y < height):
            raise r.fail(key, f"({x}, {y}) lies outside the {width} x {height} m arena")
        poses.append((float(x), float(y), math.radians(h)))
    robot_files = r.get("robots", list)
    if not robot_files:
        raise r.fail("robots", "must list at least one robot file")
    if not all(isinstance(f, str) and f for f in robot_files):
        raise r.fail("robots", f"must be robot file names (strings), got {robot_files!r}")
    connect = r.get("zenoh.connect", list, [])
    if not all(isinstance(c, str) for c in connect):
        raise r.fail("zenoh.connect", f"must be Zenoh endpoints (strings), got {connect!r}")
    robots = tuple(load_robot(r.path.parent / f) for f in robot_files)
    ids = [robot.id for robot in robots]
    if len(set(ids)) != len(ids):
        raise r.fail("robots", f"robot ids must be unique, got {ids}")
    return LabConfig(
        path=r.path, name=r.get("lab.name", str), arena_size_m=(width, height),
        corners_px=tuple(tuple(c) for c in corners), start_poses=tuple(poses),
        zenoh_mode=r.choice("zenoh.mode", ("client", "peer", "router"), "client"),
        zenoh_connect=tuple(connect), robots=robots)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)
