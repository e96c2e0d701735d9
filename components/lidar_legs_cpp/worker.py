"""Scans and odometry in, persons in the fused frame out: the component's work, without Zenoh.

`LidarWorker.on_scan` validates a scan (mmr LaserScan, or a ROS 2 LaserScan decoded from CDR), runs the
C++ detector, and turns each person from the laser frame into the fused frame with the laser's mount
and the robot's latest pose at or before the scan. Bad input raises `Rejected` with a reason the
component counts; nothing here crashes on data.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np

from components.lidar_legs_cpp.bags import scan_from_ros
from components.lidar_legs_cpp.detector import DEFAULT_MODEL, LegDetector
from components.lidar_legs_cpp.settings import LidarLegsConfig
from mmr.component import Rejected, WorkerInput, checked_stamp
from mmr.frames import to_fixed_frame
from mmr.messages import DetectedObjects, Header, LaserScan, MessageError, ObjectMsg, Odometry
from mmr.odometry import PoseHistory
from mmr.ros2 import decode_cdr

UNKNOWN_ID = "unknown"


def ros2_scan_to_message(payload: bytes) -> LaserScan:
    """A ROS 2 sensor_msgs/msg/LaserScan in CDR (what zenoh-bridge-ros2dds publishes) as an mmr LaserScan.

    Raises:
        MessageError: the payload is not a CDR LaserScan.
    """
    return scan_from_ros(decode_cdr(payload, "sensor_msgs/msg/LaserScan")).message()


class LidarWorker:
    """The detector with its frames: `on_scan` gives the DetectedObjects to publish (or None)."""

    def __init__(self, config: LidarLegsConfig) -> None:
        self.config = config
        d = config.detector
        self.detector = LegDetector(
            Path(d.model) if d.model else DEFAULT_MODEL,
            jump_distance=d.jump_distance,
            min_points=d.min_points,
            margin_threshold=d.margin_threshold,
            max_leg_distance=d.max_leg_distance,
            use_median=d.use_median,
            max_pair_distance=d.max_pair_distance,
            lone_leg_error=d.lone_leg_error,
            min_error=d.min_error,
        )
        self.counts: Counter[str] = Counter({"scans": 0, "empty_scans": 0, "legs": 0, "persons": 0})
        self.poses = PoseHistory(config.output.frame, config.output.odom_max_age,
                                 on_reset=lambda: self.counts.update(odom_clock_resets=1))
        self._seq = 0

    def inputs(self) -> list[WorkerInput]:
        i = self.config.input
        laser = [WorkerInput(i.laser_key, LaserScan, self.on_scan, i.queue_size)] if i.laser_key else []
        return [WorkerInput(i.odom_key, Odometry, self.on_odometry, 1000), *laser]

    def on_odometry(self, odom: Odometry) -> None:
        self.poses.add(odom)

    def _ranges(self, scan: LaserScan) -> np.ndarray:
        try:
            ranges = scan.ranges.to_numpy()
        except MessageError as err:
            raise Rejected("malformed", str(err)) from err
        if ranges.ndim != 1 or ranges.dtype.kind != "f":
            raise Rejected(
                "bad_ranges", f"ranges of shape {ranges.shape} and dtype {ranges.dtype}: need 1-D floats"
            )
        return ranges

    def on_scan(self, scan: LaserScan) -> DetectedObjects | None:
        cfg = self.config
        t = checked_stamp(scan.header, "scan")
        if cfg.laser.frame_id and scan.header.frame_id != cfg.laser.frame_id:
            raise Rejected(
                "wrong_frame", f"scan in frame {scan.header.frame_id!r}, expected {cfg.laser.frame_id!r}"
            )
        geometry = (scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max)
        if not all(math.isfinite(v) for v in geometry) or scan.angle_increment == 0.0:
            raise Rejected("bad_geometry", f"angle_min, angle_increment, range_min, range_max = {geometry}")
        if not scan.range_max > scan.range_min:
            raise Rejected("bad_geometry", f"range_max {scan.range_max} <= range_min {scan.range_min}")
        ranges = self._ranges(scan)
        if ranges.size == 0:
            raise Rejected("empty_scan", f"scan at t={t} has no beams")
        pose = self.poses.latest_at(t, cfg.output.odom_max_age)
        if pose is None:
            if cfg.output.require_odometry or not self.poses.empty:
                raise Rejected(
                    "no_odometry", f"no robot pose at or up to {cfg.output.odom_max_age} s before t={t}"
                )
            pose = (0.0, 0.0, 0.0)
        self.counts["scans"] += 1
        try:
            det = self.detector.detect(ranges, *geometry)
        except ValueError as err:
            raise Rejected("bad_geometry", str(err)) from err
        if det.segments == 0:
            self.counts["empty_scans"] += 1
        self.counts["legs"] += len(det.legs)
        self.counts["persons"] += len(det.persons)
        if len(det.persons) == 0 and not cfg.output.publish_empty:
            return None
        return DetectedObjects(
            header=Header(stamp=t, frame_id=cfg.output.frame, seq=self._next_seq()),
            objects=self.to_world(det.persons, pose, t),
        )

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq

    def to_world(self, persons: np.ndarray, pose: tuple[float, float, float], t: float) -> list[ObjectMsg]:
        """Persons (p, 5: x, y, score, ex, ey in the laser frame) as objects of the fused frame."""
        cfg = self.config
        mx, my, _mz, myaw = cfg.laser.mount  # z: the laser height, not a person coordinate
        ox, oy = to_fixed_frame(pose, mx, my)  # the laser's origin in the fused frame
        laser = (ox, oy, pose[2] + myaw)
        c, s = math.cos(laser[2]), math.sin(laser[2])
        out = []
        offset = cfg.output.surface_offset
        for x, y, score, ex, ey in persons.tolist():  # Python floats: msgspec does not encode numpy's
            r = math.hypot(x, y)
            if offset and r > 0.0:
                x, y = x * (1.0 + offset / r), y * (1.0 + offset / r)
            wx, wy = to_fixed_frame(laser, x, y)
            # the error ellipse's axes rotate with the laser: the diagonal of R diag(ex^2, ey^2) R^T
            wex = math.sqrt((c * ex) ** 2 + (s * ey) ** 2)
            wey = math.sqrt((s * ex) ** 2 + (c * ey) ** 2)
            c_type = cfg.output.c_type * (score if cfg.output.scale_by_score else 1.0)
            out.append(
                ObjectMsg(
                    id=UNKNOWN_ID,
                    c_id=0.0,
                    type=cfg.output.type,
                    c_type=c_type,
                    pose=(wx, wy, 0.0, 0.0, 0.0, 0.0),
                    pose_err=(wex, wey, -1.0, -1.0, -1.0, -1.0),
                    t=t,
                    source=cfg.output.generator,
                )
            )
        return out
