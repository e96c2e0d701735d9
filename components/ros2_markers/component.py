"""The fused objects in ROS 2: the MPI's `FusedSet` as visualization_msgs/msg/MarkerArray (RViz shows each
object as its uncertainty box, the paper's Figure 3, with a label) and the fused persons as
geometry_msgs/msg/PoseArray (for a people-aware planner), in CDR on Zenoh keys that zenoh-bridge-ros2dds
forwards to the ROS 2 topics of the same name as soon as a ROS 2 node subscribes to them.

    python -m components.ros2_markers etc/ros2_markers.toml

Each MarkerArray first deletes the previous markers (DELETEALL), so forgotten objects disappear; an
object is a CUBE centred on its pose, as large as twice its pose error on each axis (at least
`[markers] min_size`; an unknown z error gives a box from the floor up to the type's `[markers] heights`,
a person 1.7 m, or a flat one), coloured by type, and a
TEXT_VIEW_FACING label above it ("person 99% Ale 100% #3": type and C_type, id and C_id when known,
uid). Publications are limited to `[output] max_rate` per second of wall time (a viewer needs no more;
`throttled` counts the sets skipped). Objects with non-finite numbers are left out and counted
(`not_finite`); a payload that is no FusedSet is rejected by the base (`malformed`).
"""

from __future__ import annotations

import math
import time
from typing import Annotated, Any

import msgspec
import numpy as np

from mmr.component import Component, checked_stamp
from mmr.config import ComponentConfig, Fraction, KeyExpr, NonNegative, OptionalKeyExpr, Positive
from mmr.messages import FusedObjectMsg, FusedSet
from mmr.ros2 import encode_cdr, ros_header, typestore

UNKNOWN = "unknown"
Rgba = tuple[Fraction, Fraction, Fraction, Fraction]


class InputSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """`[input]`: the fused set."""

    key: KeyExpr = "mpi/objects"
    """The MPI's FusedSet, relative to `<robot>/` (etc/mpi.toml `[mpi] objects_key`)."""


class OutputSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """`[output]`: what is published, on absolute keys (the bridge maps key a/b to the topic /a/b)."""

    markers_key: KeyExpr = "mmr/fused_markers"
    """visualization_msgs/msg/MarkerArray: add the topic /mmr/fused_markers to RViz."""
    persons_key: OptionalKeyExpr = "mmr/persons"
    """geometry_msgs/msg/PoseArray of the fused persons ("" = not published)."""
    frame_id: Annotated[str, msgspec.Meta(min_length=1)] = "odom"
    """The ROS frame of the fused frame `world`: the frame of the robot's odometry, which
    components.ros2_odometry took as `world`."""
    max_rate: Positive = 10.0
    """Publications per second of wall time at most."""


class MarkerSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """`[markers]`: how the objects look."""

    min_size: Positive = 0.05
    """m: the smallest side of an uncertainty box (an exact pose is still visible)."""
    text_height: Positive = 0.15
    """m: the labels' letter height."""
    lifetime: NonNegative = 0.0
    """s a marker stays when no newer array comes (0 = until replaced)."""
    colors: dict[str, Rgba] = msgspec.field(default_factory=lambda: {
        "person": (0.1, 0.6, 1.0, 0.5), "chair": (1.0, 0.6, 0.1, 0.5), "table": (0.5, 0.8, 0.2, 0.5)})
    """Type -> (r, g, b, a) in [0, 1]."""
    default_color: Rgba = (0.7, 0.7, 0.7, 0.5)
    """The colour of the other types."""
    heights: dict[str, Positive] = msgspec.field(default_factory=lambda: {"person": 1.7})
    """m: the box's height for a type whose fused height is unknown (the LIDAR's persons: z error -1),
    drawn from the floor up; other types are then a flat box of `min_size`."""


class Ros2MarkersConfig(ComponentConfig):
    input: InputSection = msgspec.field(default_factory=InputSection)
    output: OutputSection = msgspec.field(default_factory=OutputSection)
    markers: MarkerSection = msgspec.field(default_factory=MarkerSection)


def label(o: FusedObjectMsg) -> str:
    """What the marker's text says of an object: type and C_type, id and C_id when known, uid."""
    text = f"{o.type} {o.c_type:.0%}"
    if o.id != UNKNOWN:
        text += f" {o.id} {o.c_id:.0%}"
    return f"{text} #{o.uid}"


def _finite(o: FusedObjectMsg) -> bool:
    return all(math.isfinite(v) for v in (*o.pose, *o.pose_err, o.c_id, o.c_type, o.t))


def _quaternion(yaw: float) -> Any:
    return typestore().types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                            w=math.cos(yaw / 2))


def _pose(x: float, y: float, z: float, yaw: float) -> Any:
    T = typestore().types
    return T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=z),
                                       orientation=_quaternion(yaw))


def marker_array(fused: FusedSet, frame_id: str, style: MarkerSection) -> tuple[Any, int]:
    """The set as a MarkerArray (DELETEALL, then a box and a label per object), and how many objects
    were left out for non-finite numbers."""
    T = typestore().types
    header = ros_header(fused.header.stamp, frame_id)
    lifetime = T["builtin_interfaces/msg/Duration"](sec=int(style.lifetime),
                                                    nanosec=int(style.lifetime % 1 * 1e9))
    empty = np.zeros(0, np.uint8)

    def marker(ident: int, kind: int, action: int, pose: Any = None, scale: tuple[float, float, float] = (
            1.0, 1.0, 1.0), color: Rgba = (0.0, 0.0, 0.0, 0.0), text: str = "") -> Any:
        M = T["visualization_msgs/msg/Marker"]
        return M(header=header, ns="mmr_fused", id=ident, type=kind, action=action,
                 pose=pose or _pose(0.0, 0.0, 0.0, 0.0),
                 scale=T["geometry_msgs/msg/Vector3"](x=scale[0], y=scale[1], z=scale[2]),
                 color=T["std_msgs/msg/ColorRGBA"](r=color[0], g=color[1], b=color[2], a=color[3]),
                 lifetime=lifetime, frame_locked=False, points=[], colors=[], texture_resource="",
                 texture=T["sensor_msgs/msg/CompressedImage"](header=header, format="", data=empty),
                 uv_coordinates=[], text=text, mesh_resource="",
                 mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=empty),
                 mesh_use_embedded_materials=False)

    M = T["visualization_msgs/msg/Marker"]
    markers = [marker(0, M.CUBE, M.DELETEALL)]
    left_out = 0
    for o in fused.objects:
        if not _finite(o):
            left_out += 1
            continue
        x, y, z, yaw = o.pose[0], o.pose[1], o.pose[2], o.pose[3]
        ex, ey, ez, eyaw = o.pose_err[0], o.pose_err[1], o.pose_err[2], o.pose_err[3]
        size_x, size_y = (max(2 * e, style.min_size) for e in (ex, ey))
        if ez < 0:  # height unknown: the type's usual height from the floor, else a flat box
            size_z = style.heights.get(o.type, style.min_size)
            z = size_z / 2
        else:
            size_z = max(2 * ez, style.min_size)
        color = style.colors.get(o.type, style.default_color)
        box = _pose(x, y, z, yaw if eyaw >= 0 else 0.0)
        markers.append(marker(2 * o.uid, M.CUBE, M.ADD, box, (size_x, size_y, size_z), color))
        above = _pose(x, y, z + size_z / 2 + style.text_height, 0.0)
        markers.append(marker(2 * o.uid + 1, M.TEXT_VIEW_FACING, M.ADD, above,
                              (0.0, 0.0, style.text_height), (1.0, 1.0, 1.0, 1.0), label(o)))
    return T["visualization_msgs/msg/MarkerArray"](markers=markers), left_out


def person_poses(fused: FusedSet, frame_id: str) -> Any:
    """The fused persons' positions as a PoseArray (orientation: their yaw when known)."""
    T = typestore().types
    poses = [_pose(o.pose[0], o.pose[1], 0.0, o.pose[3] if o.pose_err[3] >= 0 else 0.0)
             for o in fused.objects if o.type == "person" and _finite(o)]
    return T["geometry_msgs/msg/PoseArray"](header=ros_header(fused.header.stamp, frame_id), poses=poses)


class Ros2Markers(Component[Ros2MarkersConfig]):
    """The MPI's FusedSet -> ROS 2 MarkerArray (RViz) and PoseArray of persons, in CDR for
    zenoh-bridge-ros2dds."""

    config_type = Ros2MarkersConfig

    def setup(self) -> None:
        out = self.config.output
        self.markers = self.publisher(out.markers_key, block=False)  # a view: the newest set wins
        self.persons = self.publisher(out.persons_key, block=False) if out.persons_key else None
        self.subscribe(self.key(self.config.input.key), FusedSet, self.on_fused, queue_size=10)
        self._next = 0.0

    def on_fused(self, fused: FusedSet, _key: str) -> None:
        now = time.monotonic()
        if now < self._next:
            self.count("throttled")
            return
        checked_stamp(fused.header, "fused set")
        self._next = now + 1.0 / self.config.output.max_rate
        out = self.config.output
        array, left_out = marker_array(fused, out.frame_id, self.config.markers)
        if left_out:
            self.count("not_finite", left_out)
        self.markers.put_raw(encode_cdr(array, "visualization_msgs/msg/MarkerArray"))
        if self.persons is not None:
            self.persons.put_raw(encode_cdr(person_poses(fused, out.frame_id), "geometry_msgs/msg/PoseArray"))
        self.count("marker_arrays")
