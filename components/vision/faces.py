"""The face component: identified faces + depth in, identified persons out.

    python -m components.vision.faces etc/faces.toml

Subscribes to (keys under `<robot>/`):
    sensors/faceid/<name>   FaceIdResult   face boxes with identity and faceprint score (what a RealSense ID
                                           device gives), with the depth image registered to its camera
    sensors/rgbd/<camera>   RGBDFrame      only with `[recogniser] enabled`: colour frames in which dlib's
                                           encoder finds and identifies faces against the enrolment gallery
    odom                    Odometry       the robot's pose ([output] require_odometry)
Publishes DetectedObjects on `objects/<generator>`: type `person`, id = the identity (`unknown`: C_id 0),
C_id = score x `id_confidence`, C_type = score x `type_confidence`; pose = the face's 3D position from the
depth inside its box (the same C++ box extraction as objects, with the `[box]` table of faces.toml), or,
without depth, from the box's size (`[output] without_depth`).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence

from components.vision import _vision
from components.vision.objects import (
    UNKNOWN,
    array,
    intrinsics_tuple,
    mount_pose,
    robot_pose,
    world_objects,
)
from components.vision.pipeline import (
    Object3D,
    VisionInputError,
    box_params,
    camera_up,
    check_box,
    check_depth,
    check_intrinsics,
)
from components.vision.settings import FacesConfig, Mount, resolve
from mmr.component import Rejected, WorkerComponent, WorkerInput, checked_stamp
from mmr.messages import CameraIntrinsics, DetectedObjects, FaceIdResult, Header, Odometry, RGBDFrame
from mmr.odometry import PoseHistory


class FaceLocator:
    """Faces (box, identity, score) + depth -> Object3D of type person, with the identity kept beside.
    Without depth, a face's range comes from its box's width (`[output] without_depth = "size"`)."""

    def __init__(self, config: FacesConfig, mount: Mount) -> None:
        self.config = config
        self.located_by_size = 0  # faces located from their size, for want of depth
        self.params = box_params(config.box, None, camera_up(mount.pitch, mount.roll))

    def from_size(
        self, box: tuple[float, float, float, float], k: tuple[float, float, float, float]
    ) -> object:
        """The face's box from its pixel size: range fx x face_width / width, errors from size_range_error."""
        out = self.config.output
        fx, fy, cx, cy = k
        w = max(box[2] - box[0], 1.0)
        z = fx * out.face_width / w
        y = -(0.5 * (box[0] + box[2]) - cx) * z / fx
        h = -(0.5 * (box[1] + box[3]) - cy) * z / fy
        rel = out.size_range_error
        half = out.face_width / 2
        return _vision.Box3D(
            center=(z, y, h),
            extent=(0.0, out.face_width, out.face_width),
            error=(rel * z, half + rel * abs(y), half + rel * abs(h)),
            median_depth=z,
        )

    def locate(
        self,
        faces: Sequence[tuple[tuple[float, float, float, float], str, float]],
        depth: object,
        depth_scale: float,
        intrinsics: CameraIntrinsics | None,
    ) -> tuple[list[tuple[Object3D, str]], dict[str, int]]:
        """[(object, identity)] and the count of faces dropped by reason."""
        if intrinsics is None:
            raise VisionInputError("no_intrinsics", "faces without camera intrinsics cannot be located")
        k = check_intrinsics(intrinsics_tuple(intrinsics))
        by_size = self.config.output.without_depth == "size"
        d = None if depth is None and by_size else check_depth(depth, depth_scale)  # type: ignore[arg-type]
        out: list[tuple[Object3D, str]] = []
        dropped: dict[str, int] = {}
        for box, identity, score in faces:
            try:
                b, s = check_box(box, score)
            except VisionInputError as err:
                dropped[err.reason] = dropped.get(err.reason, 0) + 1
                continue
            if not identity:
                dropped["no_identity"] = dropped.get("no_identity", 0) + 1
                continue
            if s < self.config.output.min_score:
                dropped["low_score"] = dropped.get("low_score", 0) + 1
                continue
            found = None if d is None else _vision.extract_box(d, float(depth_scale), k, b, self.params)
            if found is None and by_size:
                # a box centred outside the image is no face the camera saw; without a depth image
                # no image size comes with a face-ID result, but the principal point lies near its middle
                u, v = 0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3])
                width, height = (d.shape[1], d.shape[0]) if d is not None else (2.0 * k[2] + 1.0,
                                                                                  2.0 * k[3] + 1.0)
                if not (0.0 <= u <= width and 0.0 <= v <= height):
                    dropped["bad_box"] = dropped.get("bad_box", 0) + 1
                    continue
                found = self.from_size(b, k)
                self.located_by_size += 1
            if found is None:
                dropped["no_depth_object"] = dropped.get("no_depth_object", 0) + 1
                continue
            obj = Object3D.from_box3d("face", self.config.output.type, s, b, found)
            out.append((obj, identity))
        return out, dropped


class FaceWorker:
    """The component's work without its transport: face-ID results (or colour frames, with the
    recogniser) + depth + odometry in, identified persons out; bad input raises Rejected, what happened
    is counted in `counts`. The component and `mmr experiment paper --in-process` both run it."""

    def __init__(self, config: FacesConfig) -> None:
        self.config = config
        self.device = (FaceLocator(config, config.camera.mount), mount_pose(config.camera.mount))
        self.counts: Counter[str] = Counter()
        self.poses = PoseHistory(config.output.frame, config.output.odom_max_age,
                                 on_reset=lambda: self.counts.update(odom_clock_resets=1))
        self.recogniser = None
        if config.recogniser.enabled:
            from components.vision.facerec import FaceRecogniser

            r = config.recogniser
            self.recogniser = FaceRecogniser.from_gallery(
                resolve(r.gallery), threshold=r.threshold, upsample=r.upsample, jitters=r.jitters
            )
            self.camera = (FaceLocator(config, r.mount), mount_pose(r.mount))

    def inputs(self) -> list[WorkerInput]:
        c = self.config
        return [
            WorkerInput(f"sensors/faceid/{c.camera.name}", FaceIdResult, self.on_faces),
            *([WorkerInput(f"sensors/rgbd/{c.recogniser.camera}", RGBDFrame, self.on_frame, 2)]
              if c.recogniser.enabled else []),
            *([WorkerInput("odom", Odometry, self.on_odometry)] if c.output.require_odometry else []),
        ]

    def on_odometry(self, msg: Odometry) -> None:
        self.poses.add(msg)  # unusable odometry raises OdometryError, a Rejected: counted by reason

    def on_faces(self, msg: FaceIdResult) -> DetectedObjects | None:
        checked_stamp(msg.header, "face-ID result")
        faces = [(f.box, f.identity, f.score) for f in msg.faces]
        return self._objects(
            self.device, msg.header, faces, array(msg.depth, "depth"), msg.depth_scale, msg.intrinsics
        )

    def on_frame(self, msg: RGBDFrame) -> DetectedObjects | None:
        checked_stamp(msg.header, "frame")
        color = array(msg.color, "color")
        if color is None:
            raise Rejected("no_color", "an RGBDFrame without a colour image")
        if self.recogniser is None:
            raise RuntimeError("colour frames need [recogniser] enabled")
        faces = [
            (f.box, f.identity, f.score if f.identity != UNKNOWN else 1.0)
            for f in self.recogniser.recognise(color)
        ]
        objects = None if not faces else self._objects(
            self.camera, msg.header, faces, array(msg.depth, "depth"), msg.depth_scale, msg.intrinsics
        )
        self.counts["frames"] += 1  # after the pose: a frame refused as no_odometry may be tried again
        return objects

    def _objects(
        self,
        where: tuple[FaceLocator, _vision.Pose6],
        header: Header,
        faces: list,
        depth: object,
        depth_scale: float,
        intrinsics: CameraIntrinsics | None,
    ) -> DetectedObjects | None:
        locator, mount = where
        by_size = locator.located_by_size
        try:
            found, dropped = locator.locate(faces, depth, depth_scale, intrinsics)
        except VisionInputError as err:
            raise Rejected(err.reason, str(err)) from err
        out = self.config.output
        # the pose first: a message refused as no_odometry waits and is tried again, counted once
        pose = robot_pose(self.poses, header.stamp, out.require_odometry) if found else None
        for reason, n in dropped.items():
            self.counts[f"dropped_{reason}"] += n
        if locator.located_by_size > by_size:
            self.counts["located_by_size"] += locator.located_by_size - by_size
        if pose is None:
            return None
        ids = {id(o): identity for o, identity in found}

        def ident(o: Object3D) -> tuple[str, float]:
            identity = ids[id(o)]
            if identity == UNKNOWN:
                return UNKNOWN, 0.0
            return identity, min(1.0, o.score * out.id_confidence)

        objs = world_objects(
            [o for o, _ in found],
            header.stamp,
            pose,
            mount,
            out.generator,
            lambda o: o.score * out.type_confidence,
            ident,
        )
        objs = [o for o in objs if all(math.isfinite(v) for v in o.pose)]
        self.counts["objects"] += len(objs)
        return DetectedObjects(
            header=Header(stamp=header.stamp, frame_id=out.frame, seq=header.seq), objects=objs
        )


class FaceComponent(WorkerComponent[FacesConfig]):
    """Faces: face-ID results (or dlib on colour frames) + depth -> identified persons in the fixed frame.
    The work is `FaceWorker`'s; this class connects it to the runtime."""

    config_type = FacesConfig

    def make_worker(self) -> FaceWorker:
        return FaceWorker(self.config)


def main(argv: Sequence[str] | None = None) -> int:
    return FaceComponent.main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
