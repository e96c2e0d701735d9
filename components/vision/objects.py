"""The vision object component: RGB-D frames or upstream 2D detections + depth in, 3D objects out.

    python -m components.vision etc/vision.toml        (or python -m components.vision.objects ...)

Subscribes to (keys under `<robot>/`, `<name>` = `[camera] name`):
    sensors/rgbd/<name>              RGBDFrame      colour + depth: runs the SSD detector   ([camera] frames)
    sensors/rgbd/<name>/detections   Detections2D   upstream boxes + depth ([camera] detections)
    odom                             Odometry       the robot's pose ([output] require_odometry)
Publishes DetectedObjects on `objects/<generator>` (BLOCK): type from `[types]`, C_type = score x the type's
configured confidence, id unknown, pose = the 3D box centre in the fixed frame, pose error = half extents plus
depth noise (orientation unknown: -1).

Bad input (no depth, NaN intrinsics, a colour image of another size, no odometry) is rejected by reason and
counted in the heartbeat; detections that give no object are counted under `dropped_<reason>`.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from components.vision import _vision
from components.vision.pipeline import Located, Object3D, ObjectPipeline, VisionInputError, camera_up
from components.vision.settings import Mount, VisionConfig
from mmr.component import Rejected, WorkerComponent, WorkerInput, checked_stamp
from mmr.messages import (
    CameraIntrinsics,
    DetectedObjects,
    Detections2D,
    Header,
    MessageError,
    ObjectMsg,
    Odometry,
    RGBDFrame,
)
from mmr.odometry import PoseHistory

UNKNOWN = "unknown"


def mount_pose(m: Mount) -> _vision.Pose6:
    return _vision.Pose6(m.x, m.y, m.z, m.yaw, m.pitch, m.roll)


def frame_mount(msg: RGBDFrame | Detections2D, configured: _vision.Pose6
                ) -> tuple[_vision.Pose6, tuple[float, float, float] | None]:
    """The camera's mount for one message and the robot's up direction in its camera frame: the message's
    own (a camera that moves: the ROS 2 adapter's `[mount]`), else the configured one (up None: the
    pipeline's). A mount with a non-finite number is rejected as `bad_mount`."""
    m = msg.mount
    if m is None:
        return configured, None
    values = (m.x, m.y, m.z, m.yaw, m.pitch, m.roll)
    if not all(np.isfinite(values)):
        raise Rejected("bad_mount", f"the frame's camera mount {values} is not finite")
    return _vision.Pose6(*values), camera_up(m.pitch, m.roll)


def intrinsics_tuple(k: CameraIntrinsics) -> tuple[float, float, float, float]:
    return (k.fx, k.fy, k.cx, k.cy)


def array(a: object, what: str) -> np.ndarray | None:
    """A message's Array as numpy (None stays None); a malformed one is rejected as `bad_<what>`."""
    if a is None:
        return None
    try:
        return a.to_numpy()  # type: ignore[attr-defined]
    except MessageError as err:
        raise Rejected(f"bad_{what}", str(err)) from err


def robot_pose(poses: PoseHistory, stamp: float, require_odometry: bool) -> tuple[float, float, float]:
    """The robot's (x, y, yaw) at `stamp` from the odometry; the origin when odometry is not required (a
    fixed camera). No odometry near enough in time is rejected as `no_odometry`."""
    if not require_odometry:
        return (0.0, 0.0, 0.0)
    pose = poses.at(stamp)
    if pose is None:
        raise Rejected("no_odometry", f"no odometry within {poses.max_age} s of t={stamp}")
    return pose


def world_objects(
    found: Iterable[Object3D],
    stamp: float,
    pose: tuple[float, float, float],
    mount: _vision.Pose6,
    generator: str,
    c_type: Callable[[Object3D], float],
    ident: Callable[[Object3D], tuple[str, float]] | None = None,
) -> list[ObjectMsg]:
    """ObjectMsgs in the fixed frame: each camera-frame box through the mount and the robot's pose (x, y,
    yaw). `c_type(obj)` gives C_type, `ident(obj)` (id, C_id), by default unknown and 0."""
    msgs = []
    for o in found:
        w = _vision.to_world(o.box3d, mount, pose[0], pose[1], pose[2])
        oid, c_id = ident(o) if ident else (UNKNOWN, 0.0)
        msgs.append(
            ObjectMsg(
                id=oid,
                c_id=float(c_id),
                type=o.type,
                c_type=float(np.clip(c_type(o), 0.0, 1.0)),
                pose=(*(float(v) for v in w.center), 0.0, 0.0, 0.0),
                pose_err=(*(float(v) for v in w.error), -1.0, -1.0, -1.0),
                t=stamp,
                source=generator,
            )
        )
    return msgs


class VisionWorker:
    """The component's work without its transport: detections (or frames) + depth + odometry in,
    DetectedObjects out; bad input raises Rejected, what happened is counted in `counts`. The component
    and `mmr experiment paper --in-process` both run it."""

    def __init__(self, config: VisionConfig) -> None:
        self.config = config
        # The network is loaded only when frames are to be detected; a missing model fails here, by name.
        self.pipeline = ObjectPipeline(config, with_detector=config.camera.frames)
        self.mount = mount_pose(config.camera.mount)
        self.counts: Counter[str] = Counter()
        self.poses = PoseHistory(config.output.frame, config.output.odom_max_age,
                                 on_reset=lambda: self.counts.update(odom_clock_resets=1))

    def inputs(self) -> list[WorkerInput]:
        cam, out = self.config.camera, self.config.output
        return [
            *([WorkerInput(f"sensors/rgbd/{cam.name}", RGBDFrame, self.on_frame, 4)] if cam.frames else []),
            *([WorkerInput(f"sensors/rgbd/{cam.name}/detections", Detections2D, self.on_detections, 16)]
              if cam.detections else []),
            *([WorkerInput("odom", Odometry, self.on_odometry)] if out.require_odometry else []),
        ]

    def on_odometry(self, msg: Odometry) -> None:
        self.poses.add(msg)  # unusable odometry raises OdometryError, a Rejected: counted by reason

    def on_frame(self, msg: RGBDFrame) -> DetectedObjects | None:
        checked_stamp(msg.header, "frame")
        color = array(msg.color, "color")
        if color is None:
            raise Rejected("no_color", "an RGBDFrame without a colour image")
        depth = array(msg.depth, "depth")
        mount, up = frame_mount(msg, self.mount)
        try:
            found = self.pipeline.detect_and_locate(
                color, depth, msg.depth_scale, intrinsics_tuple(msg.intrinsics), up=up
            )
        except VisionInputError as err:
            raise Rejected(err.reason, str(err)) from err
        objects = self._objects(msg.header, found, mount)
        self.counts["frames"] += 1  # after the pose: a frame refused as no_odometry may be tried again
        return objects

    def on_detections(self, msg: Detections2D) -> DetectedObjects | None:
        checked_stamp(msg.header, "detections")
        depth = array(msg.depth, "depth")
        dets = [(d.label, d.score, d.box) for d in msg.detections]
        mount, up = frame_mount(msg, self.mount)
        try:
            found = self.pipeline.locate(dets, depth, msg.depth_scale, intrinsics_tuple(msg.intrinsics),
                                         up=up)
        except VisionInputError as err:
            raise Rejected(err.reason, str(err)) from err
        objects = self._objects(msg.header, found, mount)
        self.counts["detection_sets"] += 1
        return objects

    def _objects(self, header: Header, found: Located, mount: _vision.Pose6) -> DetectedObjects | None:
        out = self.config.output
        # the pose first: a message refused as no_odometry waits and is tried again, counted once
        pose = robot_pose(self.poses, header.stamp, out.require_odometry) if found.objects else None
        for reason, n in found.dropped.items():
            self.counts[f"dropped_{reason}"] += n
        if pose is None:
            return None
        objs = world_objects(
            found.objects,
            header.stamp,
            pose,
            mount,
            out.generator,
            lambda o: o.score * out.confidence.get(o.type, out.default_confidence),
        )
        self.counts["objects"] += len(objs)
        return DetectedObjects(
            header=Header(stamp=header.stamp, frame_id=out.frame, seq=header.seq), objects=objs
        )


class VisionObjects(WorkerComponent[VisionConfig]):
    """Vision: SSD detections (or upstream ones) + depth -> 3D boxes -> typed objects in the fixed frame.
    The work is `VisionWorker`'s; this class connects it to the runtime."""

    config_type = VisionConfig

    def make_worker(self) -> VisionWorker:
        return VisionWorker(self.config)


def main(argv: Sequence[str] | None = None) -> int:
    return VisionObjects.main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
