"""Scenario files: the world a simulation runs in, as data (TOML), validated at load.

A scenario names a room (walls), furniture (boxes, four-legged chairs, tables), people who walk along
timed waypoints with swinging legs and may carry an RFID tag and show a face, and the robot's own path.
The format is documented field by field below and in docs/simulator.md; `etc/scenarios/*.toml` are
examples. Every struct forbids unknown keys, so a typo is an error that names the key.

Times are seconds of simulation time from the start of the scenario; positions metres in the world frame
(REP-103: x forward from the robot's start, y left, z up); angles radians.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Literal

import msgspec
import tomllib

from mmr.config import ConfigError, Finite, NonNegative, Positive, load_data


class ScenarioError(ValueError):
    """A scenario file that cannot be used: unreadable, malformed, or inconsistent."""


class _S(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    pass


class Room(_S):
    """A rectangular room: four walls around [x_min, x_max] x [y_min, y_max]."""

    x_min: Finite = -2.0
    x_max: Finite = 6.0
    y_min: Finite = -3.0
    y_max: Finite = 3.0
    wall_height: Positive = 2.5  # metres
    wall_thickness: Positive = 0.1  # metres


class Furniture(_S):
    """A piece of furniture. `kind` decides the geometry:

    - `chair`: four legs of radius `leg_radius` up to the seat, a seat and a backrest (at the chair's -x
      side in its own frame, i.e. the chair faces its +x);
    - `table`: four legs and a top;
    - `box`: one solid box (cupboards, sofas, bins).
    `size` is (length along its x, width along its y, height); `seat_height` for chairs.
    """

    name: str
    kind: Literal["chair", "table", "box"]
    pose: tuple[Finite, Finite, Finite]  # x, y, yaw
    size: tuple[Positive, Positive, Positive] = (0.45, 0.45, 0.9)
    id: str = "unknown"  # the object's identity, if it has one
    leg_radius: Positive = 0.02  # metres (chairs, tables)
    seat_height: Positive = 0.45  # metres (chairs)
    track: bool = False  # evaluated by the experiment (the paper's "chair on the left")


class Waypoint(_S):
    """Where a person is at time t. Between waypoints the person moves on a straight line at constant
    speed; `yaw` (the way the person faces) is used while standing still; while moving the person faces
    the direction of motion. Omitted, it keeps the previous one."""

    t: NonNegative
    x: Finite
    y: Finite
    yaw: Finite | None = None


class Person(_S):
    """A walking person: two legs (circles of `leg_radius` in any horizontal plane below `leg_length`)
    that swing while walking, a body and a head above."""

    name: str
    id: str  # the person's identity (what face-ID and the RFID tag's owner give)
    waypoints: list[Waypoint]
    rfid_epc: str | None = None  # the EPC of the tag the person carries, if any
    tag_height: NonNegative = 1.0  # metres above the floor
    face_enrolled: bool = True  # whether the face-ID device knows this face
    leg_radius: Positive = 0.06  # metres
    leg_length: Positive = 0.85  # metres, the height of the hips
    leg_spread: NonNegative = 0.2  # metres between the legs' centres, side to side
    stride: NonNegative = 0.45  # metres between the legs, fore and aft, at full swing (at laser height)
    body_radius: Positive = 0.15  # metres (an upright cylinder, hips to shoulders: a 30 cm deep torso)
    height: Positive = 1.75  # metres
    head_radius: Positive = 0.1  # metres
    sway: NonNegative = 0.02  # metres: amplitude of the slow swaying of a standing person
    # metres: amplitude of each leg's own slow wandering about its place (weight shifting, knees, clothes),
    # at 0.2-0.7 Hz; the body's centre stays put
    leg_jitter: NonNegative = 0.0
    track: bool = True  # evaluated by the experiment


class RobotPath(_S):
    """The robot's own path, like a person's (yaw while standing, direction of motion while moving).
    One waypoint: the robot stands still."""

    waypoints: list[Waypoint] = msgspec.field(
        default_factory=lambda: [Waypoint(t=0.0, x=0.0, y=0.0, yaw=0.0)])


class Scenario(_S):
    name: str
    description: str = ""
    duration: Positive = 60.0  # seconds
    seed: int = 0  # every random draw of the simulation derives from it
    room: Room = msgspec.field(default_factory=Room)
    robot: RobotPath = msgspec.field(default_factory=RobotPath)
    furniture: list[Furniture] = []
    people: list[Person] = []


def _check(s: Scenario, where: str) -> None:
    names = [f.name for f in s.furniture] + [p.name for p in s.people]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ScenarioError(f"{where}: names must be unique, repeated: {sorted(dup)}")
    tracks = [("robot", s.robot.waypoints)] + [(f"people '{p.name}'", p.waypoints) for p in s.people]
    for owner, wps in tracks:
        if not wps:
            raise ScenarioError(f"{where}: {owner}: waypoints must not be empty")
        ts = [w.t for w in wps]
        if any(b <= a for a, b in itertools.pairwise(ts)):
            raise ScenarioError(f"{where}: {owner}: waypoint times must increase strictly (got {ts})")
    r = s.room
    if r.x_max <= r.x_min or r.y_max <= r.y_min:
        raise ScenarioError(f"{where}: room: x_max/y_max must exceed x_min/y_min")

    def inside(x: float, y: float) -> bool:
        return r.x_min < x < r.x_max and r.y_min < y < r.y_max

    for owner, wps in tracks:
        for w in wps:
            if not inside(w.x, w.y):
                raise ScenarioError(f"{where}: {owner}: waypoint at t={w.t} ({w.x}, {w.y}) is not inside the "
                                    "room's walls")
    for f in s.furniture:
        if not inside(f.pose[0], f.pose[1]):
            raise ScenarioError(f"{where}: furniture '{f.name}': pose ({f.pose[0]}, {f.pose[1]}) is not "
                                "inside the room's walls")


def parse_scenario(text: str, where: str = "<scenario>") -> Scenario:
    """Parses and validates scenario TOML text; errors name `where` and the offending key."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{where}: not valid TOML: {err}") from err
    try:  # as configs are: nan refused, and the error names the key and its line
        scenario = load_data(raw, Scenario, file=where, text=text)
    except ConfigError as err:
        raise ScenarioError(str(err)) from err
    _check(scenario, where)
    return scenario


SCENARIO_DIR = Path(__file__).resolve().parents[2] / "etc" / "scenarios"


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Loads a scenario file, or a name from etc/scenarios/ (`away` -> etc/scenarios/away.toml)."""
    path = Path(path_or_name)
    if not path.suffix and not path.exists():
        path = SCENARIO_DIR / f"{path_or_name}.toml"
    try:
        text = path.read_text()
    except OSError as err:
        known = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
        raise ScenarioError(
            f"scenario {path_or_name!s}: cannot read {path} ({err.strerror}); known: {known}") from err
    return parse_scenario(text, str(path))
