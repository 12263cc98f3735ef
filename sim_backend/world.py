"""A pymunk world of many independent arenas, each with walls and e-pucks.

Arenas are tiled far apart, ARENAS_PER_SPACE of them to a pymunk Space (no
shape of one arena is ever near another's). Blocks keep the cost per arena
flat: one Space's step grows faster than its number of shapes (8x the arenas
in one Space cost 32x the time; docs/performance.md, "World scaling"), while
a few dozen arenas share a Space's fixed costs. Each arena is the rectangle
[0, W] x [0, H] in its own frame; poses are reported in that frame, and an
arena's numbers do not depend on how many arenas share its space or world.

Drive: the Chipmunk "tank" pattern. Each robot is a dynamic disc dragged by a
kinematic control body through a pivot joint and a gear joint with bounded
force and torque. Before every physics step the control bodies get the
velocity the wheels command (in the world frame, from the robot's current
heading); contacts are then solved by pymunk, so walls and other robots stop
a robot. (Overwriting the robot's own velocity before a step would drive it
through walls: see shared reference libraries.md §2.6.) Control-body
velocities are written for all bodies at once with pymunk.batch.
"""
from __future__ import annotations

import math

import numpy as np
import pymunk
import pymunk.batch as pb
from numba import njit

from controller.epuck import EpuckGeometry

_READ = pb.BodyFields.BODY_ID | pb.BodyFields.ANGLE | pb.BodyFields.POSITION | pb.BodyFields.VELOCITY \
    | pb.BodyFields.ANGULAR_VELOCITY
_WRITE = pb.BodyFields.VELOCITY | pb.BodyFields.ANGULAR_VELOCITY
_WALL_RADIUS = 0.005
# Every arena lies in [2^20, 2^21) m on both axes: one floating-point binade, so translating an arena
# changes no rounding and an arena gives bit-identical physics whatever its index or batch (positions
# are then resolved to 2^-32 m = 0.2 nm). Arena offsets are multiples of that resolution.
_BASE = 2.0 ** 20
ARENAS_PER_SPACE = 64


@njit(cache=True)
def _drive(rec, robot_rows, control_rows, commands, out):
    """Velocities to write: every body's current one, except each control body's commanded one."""
    for r in range(rec.shape[0]):
        out[r, 0], out[r, 1], out[r, 2] = rec[r, 3], rec[r, 4], rec[r, 5]
    for i in range(robot_rows.shape[0]):
        heading = rec[robot_rows[i], 0]
        c = control_rows[i]
        out[c, 0] = commands[i, 0] * math.cos(heading)
        out[c, 1] = commands[i, 0] * math.sin(heading)
        out[c, 2] = commands[i, 1]


@njit(cache=True)
def _local_poses(rec, robot_rows, offsets, per_arena, out):
    for i in range(robot_rows.shape[0]):
        r, k = robot_rows[i], i // per_arena
        out[i, 0] = rec[r, 1] - offsets[k, 0]
        out[i, 1] = rec[r, 2] - offsets[k, 1]
        out[i, 2] = math.atan2(math.sin(rec[r, 0]), math.cos(rec[r, 0]))


def start_positions(n_robots: int, arena_size, radius: float) -> np.ndarray:
    """(n_robots, 2) where a new world puts an arena's robots: on the grid, evenly spaced from the walls
    and each other, whose smallest spacing is the largest (ties: more columns; so one robot stands at
    the centre and two in a row across the middle of a square arena). Every caller then places them."""
    width, height = arena_size

    def spacing(cols):
        return min(width / (cols + 1), height / (math.ceil(n_robots / cols) + 1))
    gap, cols = max((spacing(c), c) for c in range(1, n_robots + 1))
    if gap < 2 * radius:
        raise ValueError(f"an arena of {width} x {height} m is too small for {n_robots} e-pucks "
                         f"(they would stand closer than {2 * radius} m)")
    m, rows = np.arange(n_robots), math.ceil(n_robots / cols)
    return np.stack([width * (m % cols + 1) / (cols + 1), height * (m // cols + 1) / (rows + 1)], axis=1)


class _Block:
    """One pymunk Space holding a run of consecutive arenas, and its bodies' rows in pymunk's order."""

    def __init__(self):
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.space.iterations = 10
        self.space.collision_slop = 0.0002   # m of overlap tolerated (pymunk's default 0.1 suits pixels)
        self.bodies: list[pymunk.Body] = []
        self.controls: list[pymunk.Body] = []
        self._read_buf, self._write_buf = pb.Buffer(), pb.Buffer()
        self._records = None             # the bodies' records as last read, until a step or a placement

    def index(self) -> None:
        """Rows of our bodies in pymunk's native iteration order (stable until add/remove)."""
        buf = pb.Buffer()
        pb.get_space_bodies(self.space, _READ, buf)
        row = {int(i): r for r, i in enumerate(np.frombuffer(buf.int_buf(), dtype=np.uintp))}
        self.robot_rows = np.array([row[b.id] for b in self.bodies])
        self.control_rows = np.array([row[c.id] for c in self.controls])
        self.n_records = len(row)
        self._velocities = np.zeros((self.n_records, 3))

    def records(self) -> np.ndarray:
        """The bodies' records (read once between changes: the poses read after a step serve the next step)."""
        if self._records is None:
            buf = self._read_buf
            buf.clear()
            pb.get_space_bodies(self.space, _READ, buf)
            self._records = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(self.n_records, 6)
        return self._records

    def changed(self) -> None:
        self._records = None

    def attach(self, commands: np.ndarray, poses: np.ndarray, offsets: np.ndarray, robots_per_arena: int) -> None:
        """The block's rows of the world's command and pose arrays and its arenas' offsets (views)."""
        self.commands, self.poses, self.offsets, self.robots_per_arena = commands, poses, offsets, robots_per_arena

    def read_poses(self) -> None:
        _local_poses(self.records(), self.robot_rows, self.offsets, self.robots_per_arena, self.poses)

    def step(self, dt: float) -> None:
        _drive(self.records(), self.robot_rows, self.control_rows, self.commands, self._velocities)
        self._write_buf.set_float_buf(self._velocities.ravel())
        pb.set_space_bodies(self.space, _WRITE, self._write_buf)
        self.space.step(dt)
        self._records = None


class World:
    def __init__(self, n_arenas: int = 1, robots_per_arena: int = 2, arena_size=(1.0, 1.0),
                 geometry: EpuckGeometry = EpuckGeometry(), physics_dt: float = 0.05, gap: float = 1.0):
        if n_arenas < 1 or robots_per_arena < 1:
            raise ValueError("a world needs at least one arena and one robot per arena")
        width, height = (float(v) for v in arena_size)
        if not (width > 4 * geometry.body_radius and height > 4 * geometry.body_radius):
            raise ValueError(f"arena {arena_size} is too small for e-pucks")
        if not physics_dt > 0:
            raise ValueError("physics_dt must be > 0")
        self.n_arenas, self.robots_per_arena = n_arenas, robots_per_arena
        self.arena_size = (width, height)
        self.geometry = geometry
        self.physics_dt = physics_dt
        self.time = 0.0
        self._steps = 0
        pitch = _BASE * 2.0 ** -40 * math.ceil((width + gap) / (_BASE * 2.0 ** -40))
        self.offsets = np.array([[_BASE + k * pitch, _BASE] for k in range(n_arenas)])
        self._blocks = [_Block() for _ in range(0, n_arenas, ARENAS_PER_SPACE)]
        starts = start_positions(robots_per_arena, self.arena_size, geometry.body_radius)
        for k in range(n_arenas):
            block = self._blocks[k // ARENAS_PER_SPACE]
            self._add_walls(block.space, self.offsets[k])
            for xy in starts:
                self._add_robot(block, self.offsets[k] + xy, 0.0)
        self.commands = np.zeros((self.n_robots, 2))   # (v m/s, omega rad/s) per robot
        self._poses = np.zeros((self.n_robots, 3))
        self._poses_valid = False
        per_block = ARENAS_PER_SPACE * robots_per_arena
        for b, block in enumerate(self._blocks):
            robots = slice(b * per_block, (b + 1) * per_block)
            block.index()
            block.attach(self.commands[robots], self._poses[robots],
                         self.offsets[b * ARENAS_PER_SPACE:(b + 1) * ARENAS_PER_SPACE], robots_per_arena)

    # ---- construction -----------------------------------------------------------
    def _add_walls(self, space: pymunk.Space, origin) -> None:
        w, h = self.arena_size
        corners = [origin + c for c in ((0, 0), (w, 0), (w, h), (0, h))]
        for a, b in zip(corners, corners[1:] + corners[:1]):
            seg = pymunk.Segment(space.static_body, tuple(a), tuple(b), _WALL_RADIUS)
            seg.friction, seg.elasticity = 0.3, 0.0
            # the wall's surface is the arena border: push the segment out by its radius
            normal = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
            seg.unsafe_set_endpoints(tuple(a - normal * _WALL_RADIUS), tuple(b - normal * _WALL_RADIUS))
            space.add(seg)

    def _add_robot(self, block: _Block, position, heading) -> None:
        g = self.geometry
        body = pymunk.Body()
        disc = pymunk.Circle(body, g.body_radius)
        disc.mass, disc.friction, disc.elasticity = g.mass, 0.5, 0.0
        body.position, body.angle = tuple(position), heading
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        control.position = body.position
        pivot = pymunk.PivotJoint(control, body, (0, 0), (0, 0))
        pivot.max_bias, pivot.max_force = 0.0, g.max_force
        gear = pymunk.GearJoint(control, body, 0.0, 1.0)
        gear.max_bias, gear.max_force = 0.0, g.max_torque
        block.space.add(body, disc, control, pivot, gear)
        block.bodies.append(body)
        block.controls.append(control)

    # ---- state ------------------------------------------------------------------
    @property
    def n_robots(self) -> int:
        return self.n_arenas * self.robots_per_arena

    def poses(self) -> np.ndarray:
        """(n_arenas, robots_per_arena, 3) local (x, y, heading in (-pi, pi])."""
        if not self._poses_valid:
            for block in self._blocks:
                block.read_poses()
            self._poses_valid = True
        return self._poses.reshape(self.n_arenas, self.robots_per_arena, 3).copy()

    def place(self, robot: int, pose) -> None:
        x, y, heading = (float(v) for v in pose)
        w, h = self.arena_size
        r = self.geometry.body_radius
        if not (r <= x <= w - r and r <= y <= h - r) or not math.isfinite(heading):
            raise ValueError(f"pose {pose} is outside arena [0, {w}] x [0, {h}] (robot radius {r})")
        arena = robot // self.robots_per_arena
        block = self._blocks[arena // ARENAS_PER_SPACE]
        i = robot - arena // ARENAS_PER_SPACE * ARENAS_PER_SPACE * self.robots_per_arena
        for body in (block.bodies[i], block.controls[i]):
            body.position = tuple(self.offsets[arena] + (x, y))
            body.angle = heading
            body.velocity, body.angular_velocity = (0.0, 0.0), 0.0
        block.space.reindex_shapes_for_body(block.bodies[i])
        block.changed()
        self._poses_valid = False

    # ---- time -------------------------------------------------------------------
    def step(self) -> None:
        """One physics step of physics_dt with the current commands."""
        for block in self._blocks:
            block.step(self.physics_dt)
        self._poses_valid = False
        self._steps += 1
        self.time = self._steps * self.physics_dt

    def advance(self, dt: float) -> None:
        n = round(dt / self.physics_dt)
        if n < 0 or abs(n * self.physics_dt - dt) > 1e-9:
            raise ValueError(f"dt = {dt} s is not a whole number of physics steps of {self.physics_dt} s")
        for _ in range(n):
            self.step()
