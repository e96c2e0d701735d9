"""The simulated world at any instant: geometry for the ray casters and the ground truth.

A `World` is built from a `Scenario`. `World.at(t)` evaluates it deterministically at simulation time t:
people's positions along their waypoints, their swinging legs, their heading, and the robot's pose. The
geometry is two kinds of vertical primitives, enough for a laser at leg height and a depth camera:

- cylinders (centre x, y, radius, z_min, z_max): people's legs, bodies and heads, chair and table legs;
- oriented boxes (centre x, y, yaw, half sizes hx, hy, z_min, z_max): walls, seats, backrests, table tops.

Each primitive has an `owner`: the index of the world object it belongs to (`World.objects`), or -1 for a
wall. Sensors use owners to know what they saw (which object a depth pixel or a laser beam hit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mmr.sim.scenario import Furniture, Person, Scenario, Waypoint

WALL = -1


@dataclass(frozen=True)
class WorldObject:
    """A thing the experiment can be asked about: a person or a piece of furniture."""

    name: str
    id: str
    type: str  # person, chair, table, box
    track: bool
    size: tuple[float, float, float]  # length, width, height (metres)


@dataclass
class Geometry:
    """Arrays of primitives (one row each)."""

    cyl: np.ndarray  # (n, 5): x, y, r, z_min, z_max
    cyl_owner: np.ndarray  # (n,) int
    box: np.ndarray  # (m, 7): x, y, yaw, hx, hy, z_min, z_max
    box_owner: np.ndarray  # (m,) int


@dataclass
class PersonState:
    x: float
    y: float
    heading: float  # radians, the way the person faces
    speed: float  # m/s
    legs: tuple[tuple[float, float], tuple[float, float]]


@dataclass
class Snapshot:
    """The world at one instant."""

    t: float
    robot: tuple[float, float, float]  # x, y, yaw
    robot_velocity: tuple[float, float, float]  # vx, vy (world frame), vyaw
    geometry: Geometry
    poses: list[tuple[float, float, float, float, float, float]]  # per World.objects entry
    people: dict[int, PersonState]  # object index -> state


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


class _Track:
    """Piecewise-linear motion along timed waypoints, with the heading and the travelled distance."""

    def __init__(self, waypoints: list[Waypoint]) -> None:
        self.t = np.array([w.t for w in waypoints], dtype=float)
        self.xy = np.array([[w.x, w.y] for w in waypoints], dtype=float)
        seg = np.diff(self.xy, axis=0)
        self.seg_len = np.hypot(seg[:, 0], seg[:, 1]) if len(seg) else np.zeros(0)
        self.cum = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        # The yaw held while standing at/after each waypoint: the waypoint's own, or the last heading.
        yaws: list[float] = []
        current = waypoints[0].yaw if waypoints[0].yaw is not None else 0.0
        for i, w in enumerate(waypoints):
            if w.yaw is not None:
                current = w.yaw
            elif i > 0 and self.seg_len[i - 1] > 1e-9:
                current = math.atan2(seg[i - 1, 1], seg[i - 1, 0])
            yaws.append(current)
        self.yaw = yaws

    def at(self, t: float) -> tuple[float, float, float, float, float, float]:
        """(x, y, heading, speed, travelled distance, vyaw-free heading direction of velocity)."""
        n = len(self.t)
        if n == 1 or t <= self.t[0]:
            return float(self.xy[0, 0]), float(self.xy[0, 1]), self.yaw[0], 0.0, 0.0, 0.0
        if t >= self.t[-1]:
            return float(self.xy[-1, 0]), float(self.xy[-1, 1]), self.yaw[-1], 0.0, float(self.cum[-1]), 0.0
        i = int(np.searchsorted(self.t, t, side="right") - 1)
        dt = self.t[i + 1] - self.t[i]
        f = (t - self.t[i]) / dt
        x, y = self.xy[i] + f * (self.xy[i + 1] - self.xy[i])
        length = self.seg_len[i]
        if length < 1e-9:
            return float(x), float(y), self.yaw[i], 0.0, float(self.cum[i]), 0.0
        heading = math.atan2(self.xy[i + 1, 1] - self.xy[i, 1], self.xy[i + 1, 0] - self.xy[i, 0])
        return float(x), float(y), heading, float(length / dt), float(self.cum[i] + f * length), heading


def _rot(yaw: float, dx: float, dy: float) -> tuple[float, float]:
    c, s = math.cos(yaw), math.sin(yaw)
    return c * dx - s * dy, s * dx + c * dy


class World:
    """A scenario's world; `at(t)` gives its `Snapshot` at simulation time t (deterministic)."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.objects: list[WorldObject] = []
        self._static_cyl: list[tuple[float, ...]] = []
        self._static_cyl_owner: list[int] = []
        self._static_box: list[tuple[float, ...]] = []
        self._static_box_owner: list[int] = []
        self._static_pose: dict[int, tuple[float, float, float, float, float, float]] = {}
        self._walls(scenario)
        for f in scenario.furniture:
            idx = len(self.objects)
            self.objects.append(WorldObject(f.name, f.id, f.kind, f.track, f.size))
            self._furniture(idx, f)
        self._people: list[tuple[int, Person, _Track, float]] = []
        for k, p in enumerate(scenario.people):
            idx = len(self.objects)
            self.objects.append(WorldObject(p.name, p.id, "person", p.track,
                                            (2 * p.body_radius, 2 * p.body_radius, p.height)))
            self._people.append((idx, p, _Track(p.waypoints), 1.7 * k + 0.3))
        self._robot = _Track(scenario.robot.waypoints)

    # --- static geometry ------------------------------------------------------------------------

    def _walls(self, s: Scenario) -> None:
        r = s.room
        t, h = r.wall_thickness, r.wall_height
        cx, cy = (r.x_min + r.x_max) / 2, (r.y_min + r.y_max) / 2
        lx, ly = (r.x_max - r.x_min) / 2 + t, (r.y_max - r.y_min) / 2 + t
        for x, y, hx, hy in ((cx, r.y_max + t / 2, lx, t / 2), (cx, r.y_min - t / 2, lx, t / 2),
                             (r.x_max + t / 2, cy, t / 2, ly), (r.x_min - t / 2, cy, t / 2, ly)):
            self._static_box.append((x, y, 0.0, hx, hy, 0.0, h))
            self._static_box_owner.append(WALL)

    def _furniture(self, idx: int, f: Furniture) -> None:
        x, y, yaw = f.pose
        length, width, height = f.size
        boxes, cyls = self._static_box, self._static_cyl
        n_box, n_cyl = len(boxes), len(cyls)
        if f.kind == "box":
            boxes.append((x, y, yaw, length / 2, width / 2, 0.0, height))
        else:
            top = f.seat_height if f.kind == "chair" else height
            plate = 0.04
            r = f.leg_radius
            for sx in (-1, 1):
                for sy in (-1, 1):
                    dx, dy = _rot(yaw, sx * (length / 2 - r), sy * (width / 2 - r))
                    cyls.append((x + dx, y + dy, r, 0.0, top - plate))
            boxes.append((x, y, yaw, length / 2, width / 2, top - plate, top))
            if f.kind == "chair" and height > top:
                dx, dy = _rot(yaw, -(length / 2 - 0.02), 0.0)
                boxes.append((x + dx, y + dy, yaw, 0.02, width / 2, top, height))
        self._static_box_owner += [idx] * (len(boxes) - n_box)
        self._static_cyl_owner += [idx] * (len(cyls) - n_cyl)
        self._static_pose[idx] = (x, y, height / 2, _wrap(yaw), 0.0, 0.0)

    # --- moving parts ---------------------------------------------------------------------------

    def person_state(self, p: Person, track: _Track, phase0: float, t: float) -> PersonState:
        x, y, heading, speed, dist, _ = track.at(t)
        if speed < 1e-6:  # a standing person sways slowly
            x += p.sway * math.sin(2 * math.pi * 0.21 * t + phase0)
            y += p.sway * math.sin(2 * math.pi * 0.13 * t + 2 * phase0)
        swing = (p.stride / 2) * math.sin(math.pi * dist / p.stride) if speed > 1e-6 else 0.0
        lx, ly = _rot(heading, swing, p.leg_spread / 2)
        rx, ry = _rot(heading, -swing, -p.leg_spread / 2)
        if p.leg_jitter > 0:  # each leg wanders on its own, at incommensurate slow frequencies
            j, w = p.leg_jitter, 2 * math.pi * t
            lx += j * math.sin(0.37 * w + phase0)
            ly += j * math.sin(0.23 * w + 1.3 * phase0)
            rx += j * math.sin(0.53 * w + 2.1 * phase0)
            ry += j * math.sin(0.29 * w + 0.7 * phase0)
        return PersonState(x, y, heading, speed, ((x + lx, y + ly), (x + rx, y + ry)))

    def robot_pose(self, t: float) -> tuple[float, float, float]:
        x, y, heading, _, _, _ = self._robot.at(t)
        return x, y, heading

    def at(self, t: float) -> Snapshot:
        cyl = list(self._static_cyl)
        cyl_owner = list(self._static_cyl_owner)
        poses: list[tuple[float, float, float, float, float, float]] = [(0.0,) * 6] * len(self.objects)
        for idx, pose in self._static_pose.items():
            poses[idx] = pose
        people: dict[int, PersonState] = {}
        for idx, p, track, phase0 in self._people:
            st = self.person_state(p, track, phase0, t)
            people[idx] = st
            body_top = p.height - 2 * p.head_radius - 0.05
            for lx, ly in st.legs:
                cyl.append((lx, ly, p.leg_radius, 0.0, p.leg_length))
            cyl.append((st.x, st.y, p.body_radius, p.leg_length, body_top))
            cyl.append((st.x, st.y, p.head_radius, p.height - 2 * p.head_radius, p.height))
            cyl_owner += [idx] * 4
            poses[idx] = (st.x, st.y, p.height / 2, _wrap(st.heading), 0.0, 0.0)
        dt = 1e-3
        r0, r1 = self.robot_pose(t - dt), self.robot_pose(t + dt)
        vel = ((r1[0] - r0[0]) / (2 * dt), (r1[1] - r0[1]) / (2 * dt), _wrap(r1[2] - r0[2]) / (2 * dt))
        geom = Geometry(
            cyl=np.array(cyl, dtype=float).reshape(-1, 5),
            cyl_owner=np.array(cyl_owner, dtype=np.int32),
            box=np.array(self._static_box, dtype=float).reshape(-1, 7),
            box_owner=np.array(self._static_box_owner, dtype=np.int32),
        )
        return Snapshot(t=t, robot=self.robot_pose(t), robot_velocity=vel, geometry=geom, poses=poses,
                        people=people)
