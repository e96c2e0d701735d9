"""A robot's transforms, as ROS 2 publishes them on /tf_static and /tf (tf2_msgs/msg/TFMessage), turned into
the sensor mounts this system's configs take: the laser's `[laser] mount = [x, y, z, yaw]` and the
camera's `[camera] mount = {x, y, z, yaw, pitch, roll}`, both the sensor's pose on the robot's base frame
with R = Rz(yaw) Ry(pitch) Rx(roll) (REP 103: a positive pitch looks down). `mmr ros2 mounts` reads the
transforms once and prints the settings of fixed mounts; a camera on a moving head follows /tf at each
image's stamp through a `TransformBuffer` (the ROS 2 camera adapter's `[mount]`)."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable, Iterator

import numpy as np

from mmr.messages import Pose6

# A camera driver's optical frame (REP 103 suffix `_optical`: z forward, x right, y down) and the camera's
# body frame (x forward, y left, z up): the columns are the body's axes in optical coordinates.
OPTICAL_TO_BODY = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


class TransformError(ValueError):
    """Two frames that the transforms do not connect, or a transform that is not a rigid motion."""


def laser_setting(m: Pose6) -> str:
    """The `--set` value of the LIDAR's `[laser] mount` (a planar laser: its pitch and roll dropped)."""
    return f"laser.mount=[{_n(m.x)}, {_n(m.y)}, {_n(m.z)}, {_n(m.yaw)}]"


def camera_setting(m: Pose6) -> str:
    """The `--set` value of the vision's `[camera] mount`."""
    return (f"camera.mount={{ x = {_n(m.x)}, y = {_n(m.y)}, z = {_n(m.z)}, "
            f"yaw = {_n(m.yaw)}, pitch = {_n(m.pitch)}, roll = {_n(m.roll)} }}")


def _n(v: float) -> str:
    return f"{round(v, 4) + 0.0:g}"  # + 0.0: no "-0"


def matrix(translation: tuple[float, float, float], quaternion: tuple[float, float, float, float]
           ) -> np.ndarray:
    """The 4 x 4 homogeneous transform of a translation and a unit quaternion (x, y, z, w)."""
    x, y, z, w = quaternion
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not all(math.isfinite(v) for v in (*translation, *quaternion)) or not 0.9 < norm < 1.1:
        raise TransformError(f"translation {translation}, rotation {quaternion}: not a rigid motion "
                             "(non-finite numbers, or a quaternion that is not of unit length)")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    t = np.eye(4)
    t[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    t[:3, 3] = translation
    return t


def mount_of(t: np.ndarray) -> Pose6:
    """A 4 x 4 transform as position and yaw, pitch, roll (Z-Y-X). Looking straight up or down (pitch
    +-90 degrees) only yaw - roll or yaw + roll is defined: the roll is taken as 0 then."""
    r = t[:3, :3]
    pitch = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    if abs(r[2, 0]) > 1.0 - 1e-9:  # gimbal lock: r[0,1], r[1,1] hold the yaw when the roll is 0
        yaw, roll = math.atan2(-r[0, 1], r[1, 1]), 0.0
    else:
        yaw, roll = math.atan2(r[1, 0], r[0, 0]), math.atan2(r[2, 1], r[2, 2])
    return Pose6(float(t[0, 3]), float(t[1, 3]), float(t[2, 3]), yaw, pitch, roll)


def upside_down(t: np.ndarray) -> bool:
    """Whether a frame's z axis points down in its base: a planar laser mounted so scans mirrored."""
    return bool(t[2, 2] < 0.0)


def transforms_of(msg: object) -> Iterator[tuple[str, str, tuple[float, float, float],
                                                 tuple[float, float, float, float], float]]:
    """(parent, child, translation, quaternion x y z w, stamp in s) of each transform of a deserialised
    tf2_msgs/msg/TFMessage, the frames without a leading '/'."""
    for ts in msg.transforms:  # type: ignore[attr-defined]
        tr, q, stamp = ts.transform.translation, ts.transform.rotation, ts.header.stamp
        yield (ts.header.frame_id.lstrip("/"), ts.child_frame_id.lstrip("/"), (tr.x, tr.y, tr.z),
               (q.x, q.y, q.z, q.w), stamp.sec + stamp.nanosec * 1e-9)


def joints_between(parent_of: Callable[[str], str | None], base: str, frame: str) -> list[str]:
    """The child frames of the joints on the way from `base` to `frame` (`parent_of(child)` gives a
    frame's parent, None at a root): up from each to their common ancestor, or all the way up when they
    have none."""
    def ancestry(name: str) -> list[str]:
        names = [name.lstrip("/")]
        while (parent := parent_of(names[-1])) is not None and parent not in names:
            names.append(parent)
        return names

    up_base, up_frame = ancestry(base), ancestry(frame)
    common = next((name for name in up_frame if name in up_base), None)
    if common is None:
        return up_base + up_frame
    return up_base[:up_base.index(common)] + up_frame[:up_frame.index(common)]


class TransformTree:
    """Parent -> child transforms (each child has one parent, as in TF); `between(a, b)` composes the
    chain from frame `a` to frame `b` through their common ancestor."""

    def __init__(self) -> None:
        self._parent: dict[str, tuple[str, np.ndarray]] = {}

    def add(self, parent: str, child: str, t: np.ndarray) -> None:
        self._parent[child.lstrip("/")] = (parent.lstrip("/"), t)

    def has(self, child: str) -> bool:
        """Whether `child` has a transform from its parent here."""
        return child.lstrip("/") in self._parent

    def joints_between(self, base: str, frame: str) -> list[str]:
        """The child frames of the joints on the way from `base` to `frame`."""
        return joints_between(lambda child: self._parent[child][0] if child in self._parent else None,
                              base, frame)

    def add_message(self, msg: object) -> None:
        """Adds the transforms of a deserialised tf2_msgs/msg/TFMessage."""
        for parent, child, translation, quaternion, _ in transforms_of(msg):
            self.add(parent, child, matrix(translation, quaternion))

    @property
    def frames(self) -> list[str]:
        names = set(self._parent)
        names.update(p for p, _ in self._parent.values())
        return sorted(names)

    def _to_root(self, frame: str) -> list[tuple[str, np.ndarray]]:
        chain, seen = [], {frame}
        while frame in self._parent:
            parent, t = self._parent[frame]
            chain.append((parent, t))
            if parent in seen:
                raise TransformError(f"the transforms loop at {parent!r}")
            seen.add(parent)
            frame = parent
        return chain

    def _from_root(self, frame: str) -> tuple[str, np.ndarray]:
        """The root of `frame`'s tree and the pose of `frame` in it."""
        t = np.eye(4)
        root = frame
        for parent, step in self._to_root(frame):
            t = step @ t
            root = parent
        return root, t

    def between(self, base: str, frame: str) -> np.ndarray:
        """The pose of `frame` in `base` (p_base = T p_frame); names as TF gives them, with or without
        a leading '/'."""
        base, frame = base.lstrip("/"), frame.lstrip("/")
        frames = self.frames
        for name in (base, frame):
            if name not in frames:
                raise TransformError(f"no frame {name!r} in the transforms (frames: "
                                     f"{', '.join(frames) or 'none yet'})")
        root_b, t_b = self._from_root(base)
        root_f, t_f = self._from_root(frame)
        if root_b != root_f:
            raise TransformError(f"{base!r} and {frame!r} are in two unconnected trees (roots {root_b!r} "
                                 f"and {root_f!r})")
        return np.linalg.inv(t_b) @ t_f


class TransformNotYet(TransformError):
    """A stamp after a moving joint's newest transform, by less than `max_extrapolation`: the joint's
    transform of that instant may still come (an image can arrive before the /tf of its instant)."""


class TransformBuffer:
    """The robot's transforms over time, as a TF listener keeps them: static ones (/tf_static) for good,
    moving ones (/tf: a head's joints) as a history of `horizon` seconds per child frame, looked up at a
    stamp by interpolation (linear in position, spherical in rotation). Only the joints between the two
    frames asked for are looked up (as tf2 does: a stalled joint elsewhere in the tree does not matter).
    A stamp after a joint's newest transform, by at most `max_extrapolation`, takes that transform (or,
    with `wait=True`, raises TransformNotYet so that the caller can wait for it); later, or before its
    history, is an error."""

    def __init__(self, *, horizon: float = 10.0, max_extrapolation: float = 0.1) -> None:
        self.horizon = horizon
        self.max_extrapolation = max_extrapolation
        self._static: dict[str, tuple[str, np.ndarray]] = {}
        self._moving: dict[str, tuple[str, deque[tuple[float, np.ndarray, np.ndarray]]]] = {}

    def add_message(self, msg: object, *, static: bool) -> None:
        """Adds the transforms of a deserialised tf2_msgs/msg/TFMessage; one that is no rigid motion is
        left out (the others of the message are kept: robot_state_publisher sends every joint in one)
        and TransformError names it, after the others are in."""
        bad: list[str] = []
        for parent, child, translation, quaternion, stamp in transforms_of(msg):
            try:
                t = matrix(translation, quaternion)
            except TransformError as err:
                bad.append(f"transform {parent!r} -> {child!r}: {err}")
                continue
            if static:
                self._static[child] = (parent, t)
                self._moving.pop(child, None)
                continue
            known = self._moving.get(child)
            if known is None or known[0] != parent:
                known = self._moving[child] = (parent, deque())
            history = known[1]
            if history and stamp < history[-1][0]:  # a bag played again: time starts anew
                history.clear()
            q_unit = np.asarray(quaternion, float) / np.linalg.norm(quaternion)
            history.append((stamp, np.asarray(translation, float), q_unit))
            while history and history[0][0] < stamp - self.horizon:
                history.popleft()
        if bad:
            raise TransformError("; ".join(bad) + " (left out; the message's other transforms are kept)")

    def between(self, base: str, frame: str, stamp: float, *, wait: bool = False) -> np.ndarray:
        """The pose of `frame` in `base` at `stamp` (p_base = T p_frame); TransformError naming the joint
        that cannot be looked up there (TransformNotYet, with `wait`, for one whose transform may come)."""
        tree = TransformTree()
        for child, (parent, t) in self._static.items():
            tree.add(parent, child, t)
        for child in joints_between(self._parent_of, base, frame):
            if child in self._moving:
                parent, history = self._moving[child]
                tree.add(parent, child, self._interpolated(parent, child, history, stamp, wait))
        for child, (parent, _history) in self._moving.items():  # the others, never on the way: their
            if not tree.has(child):                             # names for the errors' list of frames
                tree.add(parent, child, np.eye(4))
        return tree.between(base, frame)

    def _parent_of(self, child: str) -> str | None:
        link = self._static.get(child) or self._moving.get(child)
        return None if link is None else link[0]

    def _interpolated(self, parent: str, child: str, history: deque[tuple[float, np.ndarray, np.ndarray]],
                      stamp: float, wait: bool) -> np.ndarray:
        first, last = history[0], history[-1]
        if stamp > last[0]:
            if stamp - last[0] > self.max_extrapolation:
                raise TransformError(f"{parent!r} -> {child!r} at t={stamp:.3f}: its newest transform is of "
                                     f"t={last[0]:.3f}, more than max_extrapolation = "
                                     f"{self.max_extrapolation} s before (is /tf still published?)")
            if wait:
                raise TransformNotYet(f"{parent!r} -> {child!r} at t={stamp:.3f}: not yet (newest "
                                      f"t={last[0]:.3f})")
            return matrix(tuple(last[1]), tuple(last[2]))
        if stamp == last[0]:
            return matrix(tuple(last[1]), tuple(last[2]))
        if stamp < first[0]:
            raise TransformError(f"{parent!r} -> {child!r} at t={stamp:.3f}: before its oldest transform "
                                 f"(t={first[0]:.3f})")
        later = len(history) - 1  # images are of the last moments: search from the newest transform back
        while history[later - 1][0] > stamp:
            later -= 1
        (t0, p0, q0), (t1, p1, q1) = history[later - 1], history[later]
        f = (stamp - t0) / (t1 - t0)
        return matrix(tuple(p0 + f * (p1 - p0)), tuple(_slerp(q0, q1, f)))


def _slerp(q0: np.ndarray, q1: np.ndarray, f: float) -> np.ndarray:
    dot = float(np.dot(q0, q1))
    if dot < 0.0:  # q and -q are one rotation: take the short way
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0 + f * (q1 - q0)
        return q / np.linalg.norm(q)
    angle = math.acos(dot)
    return (math.sin((1 - f) * angle) * q0 + math.sin(f * angle) * q1) / math.sin(angle)


def camera_body(t: np.ndarray, frame: str) -> tuple[np.ndarray, bool]:
    """A camera frame's pose as the camera body's (x forward): an optical frame (`..._optical_frame` or
    `..._optical`, z forward) is turned to the body axes; returns the pose and whether it was."""
    if not frame.endswith(("_optical_frame", "_optical")):
        return t, False
    body = t.copy()
    body[:3, :3] = t[:3, :3] @ OPTICAL_TO_BODY
    return body, True


def tree_of(messages: Iterable[object]) -> TransformTree:
    """A tree of every transform in deserialised TFMessages (a later one of a child replaces it)."""
    tree = TransformTree()
    for msg in messages:
        tree.add_message(msg)
    return tree
