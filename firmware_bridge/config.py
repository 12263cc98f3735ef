"""Lab and robot configuration files (hw_configs/*.toml): a typed schema (msgspec, unknown keys refused)
plus the rules that span fields and files; every error is one line naming the file and the key."""
from __future__ import annotations

import itertools
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import msgspec
from msgspec import Meta

from controller.epuck import AXLE_M, BODY_RADIUS_M, WHEEL_RADIUS_M

MODELS = ("e-puck1", "e-puck2")
TRANSPORTS = ("serial", "can")
PERCEPTIONS = ("ir", "tof", "tracker")     # where a robot's proximity input comes from (firmware_bridge.perception)
SHELLS = ("clear", "skirt")                # what the robot shows the others' IR (sim_backend.ir.REFLECTANCE)
# the backends a lab can name (controller.backends), and the robots each drives: (model, transport.kind)
LAB_BACKENDS = {"epuck1": ("e-puck1", "serial"), "epuck2": ("e-puck2", "serial"), "epuck2-can": ("e-puck2", "can")}
DEFAULT_CAN_NODE_ID = 42           # e-puck2_main-processor aseba_node.c: parameter "id", default 42
DEFAULT_CAN_INTERFACE = "socketcan"
EMULATED = "emulated"              # a port that starts a firmware emulator (firmware_bridge.emulators.emulator)


class ConfigError(ValueError):
    """A configuration file that is missing, unreadable or invalid; the message names file and key."""


def _between(lo: float, hi: float):
    return Annotated[float, Meta(gt=lo, lt=hi)]


Count = Annotated[int, Meta(ge=0, le=4095)]          # a raw IR count (12-bit ADC)
NAME_PATTERN = r"^[^/]+$"
Name = Annotated[str, Meta(pattern=NAME_PATTERN)]     # a bus key chunk: non-empty, no '/'
NonEmpty = Annotated[str, Meta(min_length=1)]
Number = Annotated[float, Meta(gt=-1e9, lt=1e9)]      # finite: NaN and inf fail the bounds


class _Table(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """A TOML table: every key is declared, a misspelt one is an error (not silently ignored)."""


# ---- robots/<robot>.toml ------------------------------------------------------------------------
class RobotTable(_Table):
    id: Name
    model: Literal["e-puck1", "e-puck2"]
    marker_id: Annotated[int, Meta(ge=0)]


class TransportTable(_Table):
    kind: Literal["serial", "can"]
    port: NonEmpty                 # serial port / pyserial URL, "emulated", or the CAN channel
    node_id: Annotated[int, Meta(ge=0, le=255)] | None = None    # CAN: the robot's Aseba node id (default 42)
    interface: NonEmpty | None = None                            # CAN: python-can interface (default socketcan)


class CalibrationTable(_Table):
    wheel_radius_m: _between(0.01, 0.03) = WHEEL_RADIUS_M
    axle_m: _between(0.03, 0.08) = AXLE_M
    ir_baseline: Annotated[tuple[Count, ...], Meta(min_length=8, max_length=8)] | None = None
    # ((gap_m, counts), ...) of another e-puck at known gaps, and the counts at the simulator's detection
    # gap (python -m firmware_bridge calibrate --partner)
    ir_partner_curve: Annotated[tuple[tuple[Annotated[float, Meta(ge=0, lt=1)], Annotated[float, Meta(ge=0, le=4095)]], ...],
                                Meta(min_length=2)] | None = None
    ir_partner_threshold: Annotated[int, Meta(ge=1, le=4095)] | None = None


class PerceptionTable(_Table):
    source: Literal["ir", "tof", "tracker"] = "ir"     # where the proximity input comes from
    shell: Literal["clear", "skirt"] = "clear"         # what this robot shows the others' IR


class RobotFile(_Table):
    robot: RobotTable
    transport: TransportTable
    calibration: CalibrationTable = CalibrationTable()
    perception: PerceptionTable = PerceptionTable()


# ---- lab.toml -----------------------------------------------------------------------------------
class LabTable(_Table):
    name: Name


class ArenaTable(_Table):
    width_m: _between(0.2, 20.0)
    height_m: _between(0.2, 20.0)
    corners_px: Annotated[tuple[Annotated[tuple[Number, Number], Meta()], ...],
                          Meta(min_length=4, max_length=4)] | None = None


class StartPose(_Table):
    x: Number
    y: Number
    heading_deg: Number


class ZenohTable(_Table):
    mode: Literal["client", "peer", "router"] = "client"
    connect: tuple[NonEmpty, ...] = ()


class LabFile(_Table):
    robots: Annotated[tuple[NonEmpty, ...], Meta(min_length=1)]
    lab: LabTable
    arena: ArenaTable
    start_poses: tuple[StartPose, ...] = ()
    zenoh: ZenohTable = ZenohTable()
    backend: Literal[tuple(LAB_BACKENDS)] | None = None     # default: from the robots' model and transport


# ---- what the rest of the toolkit reads ---------------------------------------------------------
# A new key is one line in its table above and (for [robot] and [calibration]) one field here.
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
    node_id: int | None = None    # CAN only: [transport] node_id (the Aseba node id)
    interface: str | None = None  # CAN only: [transport] interface (python-can)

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
    backend: str = "epuck1"       # the controller.backends name that drives the robots (LAB_BACKENDS)


def load_robot(path) -> RobotConfig:
    path = Path(path)
    data = _read_toml(path)
    if isinstance(data.get("calibration"), dict) and "ir_offsets" in data["calibration"]:
        raise ConfigError(f"{path}: calibration.ir_offsets: renamed to calibration.ir_baseline "
                          "(rerun python -m firmware_bridge calibrate, or rename the key)")
    f = _convert(path, data, RobotFile)
    t = f.transport
    if t.kind == "can":
        node_id, interface = (DEFAULT_CAN_NODE_ID if t.node_id is None else t.node_id,
                              t.interface or DEFAULT_CAN_INTERFACE)
    else:
        for key in ("node_id", "interface"):
            if getattr(t, key) is not None:
                raise ConfigError(f"{path}: transport.{key}: only for kind = \"can\", this robot is {t.kind!r}")
        node_id = interface = None
    return RobotConfig(path=path, **msgspec.structs.asdict(f.robot), transport=t.kind,
                       port=t.port, **msgspec.structs.asdict(f.calibration),
                       perception=f.perception.source, shell=f.perception.shell, node_id=node_id, interface=interface)


def load_lab(path) -> LabConfig:
    path = Path(path)
    f = _convert(path, _read_toml(path), LabFile)
    width, height = f.arena.width_m, f.arena.height_m
    robots = tuple(load_robot(path.parent / name) for name in f.robots)

    def fail(key: str, why: str) -> ConfigError:
        return ConfigError(f"{path}: {key}: {why}")

    for key in ("id", "marker_id"):
        values = [getattr(r, key) for r in robots]
        for i, j in itertools.combinations(range(len(robots)), 2):
            if values[i] == values[j]:
                raise fail(f"robots[{j}]", f"{robots[j].path.name} has the same {key} ({values[j]!r}) as "
                                           f"{robots[i].path.name}; each robot needs its own")
    for i, j in itertools.combinations(range(len(robots)), 2):   # two robots cannot share one serial link
        a, b = robots[i], robots[j]
        if a.transport == b.transport == "serial" and a.port == b.port != EMULATED:
            raise fail(f"robots[{j}]", f"{b.path.name} has the same transport.port ({b.port!r}) as {a.path.name}")
        if a.transport == b.transport == "can" and a.node_id == b.node_id:
            raise fail(f"robots[{j}]", f"{b.path.name} has the same transport.node_id ({b.node_id}) as "
                                       f"{a.path.name}; robots on one CAN bus need their own")
    if f.start_poses and len(f.start_poses) < len(robots):
        raise fail("start_poses", _too_few_poses(len(f.start_poses), len(robots)))
    r = BODY_RADIUS_M
    for i, pose in enumerate(f.start_poses):
        if not (r <= pose.x <= width - r and r <= pose.y <= height - r):
            raise fail(f"start_poses[{i}]", f"({pose.x}, {pose.y}) puts the robot (radius {r} m) outside "
                                            f"the {width} x {height} m arena")
    for i, j in itertools.combinations(range(len(f.start_poses)), 2):
        a, b = f.start_poses[i], f.start_poses[j]
        if math.hypot(a.x - b.x, a.y - b.y) < 2 * r:
            raise fail(f"start_poses[{j}]", f"({b.x}, {b.y}) overlaps start_poses[{i}] ({a.x}, {a.y}): "
                                            f"robots {2 * r} m across need their centres at least that far apart")
    return LabConfig(
        path=path, name=f.lab.name, arena_size_m=(width, height),
        corners_px=tuple(f.arena.corners_px or ()),
        start_poses=tuple((p.x, p.y, math.radians(p.heading_deg)) for p in f.start_poses),
        zenoh_mode=f.zenoh.mode, zenoh_connect=tuple(f.zenoh.connect), robots=robots,
        backend=f.backend or default_backend(path, robots[0]))


def default_backend(lab_path: Path, robot: RobotConfig) -> str:
    """The backend that drives robots of this model over this transport (the lab file may name one)."""
    for name, kind in LAB_BACKENDS.items():
        if kind == (robot.model, robot.transport):
            return name
    raise ConfigError(f"{lab_path}: backend: no backend drives {robot.model} robots over {robot.transport} "
                      f"({robot.path.name}); the lab backends are {', '.join(LAB_BACKENDS)}")


def _too_few_poses(given: int, robots: int) -> str:
    return f"{given} given for {robots} robots: give one [[start_poses]] per robot (where it starts every episode)"


def require_start_poses(lab: LabConfig) -> None:
    """What a lab run needs beyond a loadable lab: a start pose per robot (homing drives them there)."""
    if len(lab.start_poses) < len(lab.robots):
        raise ConfigError(f"{lab.path}: start_poses: {_too_few_poses(len(lab.start_poses), len(lab.robots))}")


# ---- reading and error messages -----------------------------------------------------------------
def _read_toml(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{path}: not valid TOML: nested too deeply") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:   # ValueError: e.g. a NUL in the path
        raise ConfigError(f"{path}: cannot read: {exc}") from None


# what a key must be, said whole (msgspec names only the first bound or item that failed)
HINTS = {
    "calibration.ir_baseline": "must be 8 integers in 0..4095",
    "calibration.ir_partner_curve": "must be at least 2 [gap_m, counts] pairs, gap 0..1 m, counts 0..4095",
    "calibration.ir_partner_threshold": "must be an integer in 1..4095",
    "arena.corners_px": "must be 4 [x, y] pixel pairs (the arena's corners in the camera image)",
    "arena.width_m": "must be a number between 0.2 and 20", "arena.height_m": "must be a number between 0.2 and 20",
    "calibration.wheel_radius_m": "must be a number between 0.01 and 0.03",
    "calibration.axle_m": "must be a number between 0.03 and 0.08",
}
_AT = re.compile(r"^(?P<what>.*?)(?: - at `\$(?P<at>[^`]*)`)?$", re.S)
_FIELD = re.compile(r"^Object (?P<kind>contains unknown|missing required) field `(?P<name>[^`]*)`$")


def _convert(path: Path, data: dict, schema):
    try:
        return msgspec.convert(data, schema)
    except msgspec.ValidationError as exc:
        raise ConfigError(f"{path}: {_explain(str(exc), data, schema)}") from None


def _explain(message: str, data, schema) -> str:
    """msgspec's "Expected `int`, got `str` - at `$.robot.marker_id`" as "robot.marker_id: must be int, got 'one'"."""
    m = _AT.match(message)
    what, at = m["what"], (m["at"] or "").lstrip(".")
    field = _FIELD.match(what)
    if field:
        key = f"{at}.{field['name']}" if at else field["name"]
        return f"{key}: {'unknown key' if field['kind'] == 'contains unknown' else 'missing'}"
    key = re.sub(r"\[\d+\].*$", "", at)
    if key in HINTS:
        value = data
        for part in key.split("."):
            value = value.get(part) if isinstance(value, dict) else None
        return f"{key}: {HINTS[key]}, got {value!r}"
    parts = [int(p) if p.isdigit() else p for p in re.findall(r"[^.\[\]]+", at)]
    value, kind = data, schema
    for part in parts:
        try:
            value = value[part]
        except (KeyError, IndexError, TypeError):
            value = None
        kind = _field_type(kind, part)
    options = getattr(kind, "__args__", None) if getattr(kind, "__origin__", None) is Literal else None
    why = f"must be one of {', '.join(options)}" if options else what.replace("Expected", "must be").replace("`", "")
    why = why.replace(f"str matching regex {NAME_PATTERN!r}", "a non-empty name without '/'")
    why += f" {value!r}" if ", got" in why else f", got {value!r}"
    return f"{at}: {why}" if at else why


def _field_type(kind, part):
    """The declared type of field (or item) ``part`` of ``kind``, for naming a Literal's options."""
    while getattr(kind, "__metadata__", None) is not None:     # Annotated[...]
        kind = kind.__origin__
    if isinstance(kind, type) and issubclass(kind, msgspec.Struct) and isinstance(part, str):
        hints = {f.name: f.type for f in msgspec.structs.fields(kind)}
        kind = hints.get(part)
        options = [k for k in getattr(kind, "__args__", ()) if k is not type(None)]
        if len(options) == 1 and getattr(options[0], "__origin__", None) is Literal:   # Literal[...] | None
            return options[0]
        return kind
    return None
