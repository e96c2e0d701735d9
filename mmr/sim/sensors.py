"""Sensor models: from a world `Snapshot` to the raw message each real sensor (or its driver) would send.

Each sensor has a `rate` (Hz), a `key` (relative to `<robot>/`) and `measure(snapshot) -> message | None`.
Noise comes from a numpy Generator seeded from the scenario's seed and the sensor's index, so a run is
reproducible. Message timestamps are the snapshot's time: the simulation clock is the perception time.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from mmr import messages as m
from mmr.frames import to_fixed_frame
from mmr.sim.config import CameraConfig, DetectorConfig, FaceConfig, LaserConfig, RfidConfig, SimConfig
from mmr.sim.raycast import cast_2d, cast_3d, cast_3d_level
from mmr.sim.world import Snapshot, World


class Sensor(Protocol):
    name: str
    key: str
    rate: float

    def measure(self, snap: Snapshot) -> m._Message | None: ...


class Laser:
    """Ray-cast LIDAR scans (LaserScan, ROS conventions: +inf = no return, NaN = a failed reading)."""

    def __init__(self, cfg: LaserConfig, rng: np.random.Generator) -> None:
        self.cfg, self.rng = cfg, rng
        self.name, self.key, self.rate = "laser", f"sensors/laser/{cfg.name}", cfg.rate
        self.increment = cfg.fov / cfg.beams
        self.angle_min = -cfg.fov / 2
        self.local_angles = self.angle_min + self.increment * np.arange(cfg.beams)
        self.seq = 0

    def ranges(self, snap: Snapshot) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free ranges and the owner of each beam (for tests and the benchmark)."""
        c = self.cfg
        ox, oy = to_fixed_frame(snap.robot, c.mount[0], c.mount[1])
        yaw = snap.robot[2] + c.mount[3]
        return cast_2d(snap.geometry, (ox, oy, c.mount[2]), yaw + self.local_angles, c.range_max)

    def measure(self, snap: Snapshot) -> m.LaserScan:
        c = self.cfg
        r, _ = self.ranges(snap)
        r = r + self.rng.normal(0.0, c.range_noise, r.shape)
        r[r < c.range_min] = -np.inf
        r[self.rng.random(r.shape) < c.dropout] = np.nan
        self.seq += 1
        return m.LaserScan(
            header=m.Header(stamp=snap.t, frame_id=c.frame_id, seq=self.seq),
            angle_min=self.angle_min, angle_increment=self.increment,
            range_min=c.range_min, range_max=c.range_max,
            ranges=m.Array.from_numpy(r.astype(np.float32)),
        )


class DepthCamera:
    """A pinhole depth camera by ray casting; gives depth (metres) and the owner of every pixel."""

    def __init__(self, cfg: CameraConfig) -> None:
        self.cfg = cfg
        u, v = np.meshgrid(np.arange(cfg.width), np.arange(cfg.height))
        # camera body frame (REP-103): x forward, y left, z up; forward component 1, so s = depth
        self._dirs = np.stack([np.ones(u.size), -(u.ravel() - cfg.cx) / cfg.fx,
                               -(v.ravel() - cfg.cy) / cfg.fy], axis=1)
        self._a = -(np.arange(cfg.width) - cfg.cx) / cfg.fx
        self._b = -(np.arange(cfg.height) - cfg.cy) / cfg.fy
        self.intrinsics = m.CameraIntrinsics(fx=cfg.fx, fy=cfg.fy, cx=cfg.cx, cy=cfg.cy)

    def pose(self, snap: Snapshot) -> tuple[np.ndarray, np.ndarray]:
        """The camera's origin and rotation (camera body frame -> world)."""
        c = self.cfg
        ox, oy = to_fixed_frame(snap.robot, c.mount[0], c.mount[1])
        yaw, pitch = snap.robot[2] + c.mount[3], c.mount[4]
        cy_, sy_, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
        rz = np.array([[cy_, -sy_, 0], [sy_, cy_, 0], [0, 0, 1]])
        ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])  # positive pitch looks down
        return np.array([ox, oy, c.mount[2]]), rz @ ry

    def render(self, snap: Snapshot) -> tuple[np.ndarray, np.ndarray]:
        """Depth (metres along the optical axis, inf = nothing) and the owner of every pixel."""
        origin, rot = self.pose(snap)
        c = self.cfg
        if c.mount[4] == 0.0:  # level camera: the fast column-wise caster
            return cast_3d_level(snap.geometry, origin, snap.robot[2] + c.mount[3], self._a, self._b)
        depth, owner = cast_3d(snap.geometry, origin, self._dirs @ rot.T)
        shape = (c.height, c.width)
        return depth.reshape(shape), owner.reshape(shape)

    def project(self, snap: Snapshot, p: tuple[float, float, float]) -> tuple[float, float, float] | None:
        """Pixel (u, v) and depth of a world point, or None behind the camera."""
        origin, rot = self.pose(snap)
        q = rot.T @ (np.asarray(p) - origin)
        if q[0] <= 0.05:
            return None
        c = self.cfg
        return c.cx - c.fx * q[1] / q[0], c.cy - c.fy * q[2] / q[0], float(q[0])

    def depth_array(self, depth: np.ndarray, rng: np.random.Generator) -> m.Array:
        c = self.cfg
        finite = np.isfinite(depth)
        noisy = np.where(finite, depth, 0.0)
        noisy = noisy + rng.normal(0.0, 1.0, depth.shape) * c.depth_noise * noisy ** 2
        valid = finite & (noisy > 0.1) & (noisy < c.depth_max)
        mm_ = np.where(valid, np.round(noisy * c.depth_scale), 0).clip(0, 65535).astype(np.uint16)
        return m.Array.from_numpy(mm_)


class Detector:
    """The upstream 2D detector (the paper's NCS2 running MobileNet-SSD) on ray-cast frames: boxes of the
    visible pixels of each object, with misses, false positives, jitter and class confusion."""

    def __init__(self, camera: DepthCamera, cfg: DetectorConfig, world: World,
                 rng: np.random.Generator) -> None:
        self.camera, self.cfg, self.world, self.rng = camera, cfg, world, rng
        self.name, self.rate = "camera", camera.cfg.rate
        self.key = f"sensors/rgbd/{camera.cfg.name}/detections"
        self.seq = 0

    def measure(self, snap: Snapshot) -> m.Detections2D:
        cam, c, rng = self.camera.cfg, self.cfg, self.rng
        depth, owner = self.camera.render(snap)
        dets: list[m.Detection2D] = []
        for idx in np.unique(owner[owner >= 0]):
            obj = self.world.objects[int(idx)]
            if obj.type not in c.labels:
                continue
            vs, us = np.nonzero(owner == idx)
            if len(us) < c.min_pixels or rng.random() >= c.p_detect.get(obj.type, 0.0):
                continue
            box = np.array([us.min(), vs.min(), us.max() + 1, vs.max() + 1], dtype=float)
            w, h = box[2] - box[0], box[3] - box[1]
            box += rng.normal(0.0, c.jitter, 4) * np.array([w, h, w, h])
            label = c.labels[obj.type]
            if rng.random() < c.p_confuse:
                label = c.confuse_with.get(obj.type, label)
            score = float(np.clip(rng.normal(c.score_mean.get(obj.type, 0.9), c.score_std), 0.01, 1.0))
            dets.append(self._det(label, score, box))
        n_fp = rng.poisson(c.false_positives)
        for _ in range(n_fp):
            w, h = rng.uniform(0.1, 0.4) * cam.width, rng.uniform(0.15, 0.6) * cam.height
            x0, y0 = rng.uniform(0, cam.width - w), rng.uniform(0, cam.height - h)
            label = list(c.labels.values())[int(rng.integers(len(c.labels)))]
            dets.append(self._det(label, c.false_score, np.array([x0, y0, x0 + w, y0 + h])))
        self.seq += 1
        return m.Detections2D(
            header=m.Header(stamp=snap.t, frame_id=cam.frame_id, seq=self.seq), detections=dets,
            intrinsics=self.camera.intrinsics, depth=self.camera.depth_array(depth, rng),
            depth_scale=cam.depth_scale,
        )

    def _det(self, label: str, score: float, box: np.ndarray) -> m.Detection2D:
        cam = self.camera.cfg
        x0, y0 = float(np.clip(box[0], 0, cam.width - 1)), float(np.clip(box[1], 0, cam.height - 1))
        x1, y1 = float(np.clip(box[2], x0 + 1, cam.width)), float(np.clip(box[3], y0 + 1, cam.height))
        return m.Detection2D(label=label, score=score, box=(x0, y0, x1, y1))


class FaceId:
    """A face-ID device: when a person is near, in view and turned to the robot, now and then it returns
    the face box with the identity (or `unknown` if not enrolled) and a faceprint score."""

    def __init__(self, camera: DepthCamera, cfg: FaceConfig, world: World, rng: np.random.Generator) -> None:
        self.camera, self.cfg, self.world, self.rng = camera, cfg, world, rng
        self.name, self.key, self.rate = "face", f"sensors/faceid/{cfg.name}", cfg.rate
        self.seq = 0
        indices = [k for k, o in enumerate(world.objects) if o.type == "person"]
        self._people = dict(zip(indices, world.scenario.people, strict=True))

    def visible_faces(self, snap: Snapshot) -> list[tuple[int, float, float, float]]:
        """(object index, u, v, depth) of faces near, in view and facing the camera (ignores occlusion)."""
        out = []
        origin, _ = self.camera.pose(snap)
        for idx, st in snap.people.items():
            p = self._people[idx]
            dx, dy = origin[0] - st.x, origin[1] - st.y
            dist = math.hypot(dx, dy)
            off = math.atan2(dy, dx) - st.heading  # how far the face is turned from the camera
            turn = abs(math.atan2(math.sin(off), math.cos(off)))
            if dist > self.cfg.max_range or turn > self.cfg.max_angle:
                continue
            pix = self.camera.project(snap, (st.x, st.y, p.height - p.head_radius))
            if pix is None:
                continue
            u, v, d = pix
            if 0 <= u < self.camera.cfg.width and 0 <= v < self.camera.cfg.height:
                out.append((idx, u, v, d))
        return out

    def measure(self, snap: Snapshot) -> m.FaceIdResult | None:
        faces = self.visible_faces(snap)
        if not faces:
            return None
        depth, owner = self.camera.render(snap)
        cam = self.camera.cfg
        out = []
        for idx, u, v, d in faces:
            if owner[int(v), int(u)] != idx:  # occluded
                continue
            p = self._people[idx]
            half = cam.fx * p.head_radius / d
            box = (max(0.0, u - half), max(0.0, v - half), min(float(cam.width), u + half),
                   min(float(cam.height), v + half))
            score = float(np.clip(self.rng.normal(self.cfg.score_mean, self.cfg.score_std), 0.01, 1.0))
            box = tuple(float(v) for v in box)
            out.append(m.FaceId(box=box, identity=p.id if p.face_enrolled else "unknown", score=score))
        if not out:
            return None
        self.seq += 1
        return m.FaceIdResult(header=m.Header(stamp=snap.t, frame_id=cam.frame_id, seq=self.seq),
                              faces=out, intrinsics=self.camera.intrinsics,
                              depth=self.camera.depth_array(depth, self.rng), depth_scale=cam.depth_scale)


class Odom:
    def __init__(self, rate: float, world_frame: str) -> None:
        self.name, self.key, self.rate, self.frame = "odometry", "odom", rate, world_frame
        self.seq = 0

    def measure(self, snap: Snapshot) -> m.Odometry:
        self.seq += 1
        x, y, yaw = snap.robot
        vx, vy, vyaw = snap.robot_velocity
        return m.Odometry(header=m.Header(stamp=snap.t, frame_id=self.frame, seq=self.seq),
                          x=x, y=y, yaw=yaw, vx=vx, vy=vy, vyaw=vyaw)


class GroundTruthSensor:
    def __init__(self, rate: float, world: World, world_frame: str) -> None:
        self.name, self.key, self.rate = "ground_truth", "sim/ground_truth", rate
        self.world, self.frame = world, world_frame
        self.seq = 0

    def measure(self, snap: Snapshot) -> m.GroundTruth:
        self.seq += 1
        objs = [m.GroundTruthObject(name=o.name, id=o.id, type=o.type, pose=snap.poses[i], size=o.size)
                for i, o in enumerate(self.world.objects)]
        return m.GroundTruth(header=m.Header(stamp=snap.t, frame_id=self.frame, seq=self.seq),
                             robot=snap.robot, objects=objs, scenario=self.world.scenario.name)


def build_sensors(cfg: SimConfig, world: World, seed: int) -> tuple[list[Sensor], list[str]]:
    """The enabled sensors of a configuration, and notes on those that could not be built."""
    def rng(k: int) -> np.random.Generator:
        return np.random.default_rng([seed, k])

    sensors: list[Sensor] = []
    notes: list[str] = []
    # odometry first: the earliest phase, so that the first scan or frame already has a robot pose
    if cfg.odometry.enabled:
        sensors.append(Odom(cfg.odometry.rate, cfg.sim.world_frame))
    camera = DepthCamera(cfg.camera)
    if cfg.laser.enabled:
        sensors.append(Laser(cfg.laser, rng(1)))
    if cfg.camera.enabled:
        sensors.append(Detector(camera, cfg.detector, world, rng(2)))
    if cfg.face.enabled:
        sensors.append(FaceId(DepthCamera(cfg.face.camera), cfg.face, world, rng(3)))
    if cfg.rfid.enabled:
        try:
            from mmr.sim.rfid import RfidReader
            sensors.append(RfidReader(cfg.rfid, world, rng(4)))
        except (ImportError, OSError, ValueError) as err:
            notes.append(f"rfid: not simulated ({err})")
    if cfg.ground_truth.enabled:
        sensors.append(GroundTruthSensor(cfg.ground_truth.rate, world, cfg.sim.world_frame))
    return sensors, notes


__all__ = [
    "DepthCamera",
    "Detector",
    "FaceId",
    "GroundTruthSensor",
    "Laser",
    "Odom",
    "RfidConfig",
    "Sensor",
    "build_sensors",
]
