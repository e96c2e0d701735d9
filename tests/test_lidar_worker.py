"""The LIDAR component's work without Zenoh: frames, odometry at or before the scan, bad input by reason."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest

from components.lidar_legs_cpp.bags import ScanRecord
from components.lidar_legs_cpp.settings import LidarLegsConfig
from components.lidar_legs_cpp.synthetic import cast_circle
from components.lidar_legs_cpp.worker import LidarWorker, ros2_scan_to_message
from mmr.component import Rejected
from mmr.config import ComponentSection
from mmr.messages import Array, Header, LaserScan, MessageError, Odometry
from mmr.odometry import PoseHistory

FOV = 4.71238898
N = 768


def person_scan(x: float, y: float, t: float = 1.0, frame: str = "laser") -> LaserScan:
    """A 270-degree, 768-beam scan of a room 4 m around, with a person's two legs at (x, y +- 0.12)."""
    inc = FOV / N
    ranges = np.full(N, 4.0)
    for cy in (y + 0.12, y - 0.12):
        rec = ScanRecord(t, frame, ranges.astype(np.float32), -FOV / 2, inc, 0.05, 25.0)
        ranges = cast_circle(rec, x, cy, 0.07)
    return LaserScan(
        header=Header(stamp=t, frame_id=frame),
        angle_min=-FOV / 2,
        angle_increment=inc,
        range_min=0.05,
        range_max=25.0,
        ranges=Array.from_numpy(ranges.astype(np.float32)),
    )


def ros2_scan_cdr(scan: LaserScan) -> bytes:
    """`scan` as a ROS 2 sensor_msgs/msg/LaserScan in CDR: what zenoh-bridge-ros2dds publishes and a ROS 2
    bag stores."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    t = scan.header.stamp
    sec = math.floor(t)
    ranges = np.array(scan.ranges.to_numpy(), np.float32)
    msg = T["sensor_msgs/msg/LaserScan"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t - sec) * 1e9)),
            frame_id=scan.header.frame_id,
        ),
        angle_min=scan.angle_min,
        angle_max=scan.angle_min + (len(ranges) - 1) * scan.angle_increment,
        angle_increment=scan.angle_increment,
        time_increment=0.0,
        scan_time=0.05,
        range_min=scan.range_min,
        range_max=scan.range_max,
        ranges=ranges,
        intensities=np.zeros(0, np.float32),
    )
    return bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/LaserScan"))


def config(**output) -> LidarLegsConfig:
    cfg = LidarLegsConfig(component=ComponentSection(name="lidar"))
    return msgspec.structs.replace(cfg, output=msgspec.structs.replace(cfg.output, **output))


def odom(t: float, x: float, y: float, yaw: float, frame: str = "world") -> Odometry:
    return Odometry(header=Header(stamp=t, frame_id=frame), x=x, y=y, yaw=yaw)


def test_person_in_the_world_frame_through_mount_and_pose() -> None:
    cfg = config()
    cfg = msgspec.structs.replace(cfg, laser=msgspec.structs.replace(cfg.laser, mount=(0.2, 0.0, 0.3, 0.0)))
    w = LidarWorker(cfg)
    w.on_odometry(odom(0.5, 1.0, 2.0, math.pi / 2))  # robot at (1, 2) facing +y
    w.on_odometry(odom(5.0, 9.0, 9.0, 0.0))  # after the scan: must not be used
    out = w.on_scan(person_scan(1.5, 0.0, t=1.0))
    assert out is not None and len(out.objects) == 1
    p = out.objects[0]
    # the person 1.5 m ahead of a laser 0.2 m ahead of the robot; the legs are seen at their near side
    assert p.pose[0] == pytest.approx(1.0, abs=0.05)
    assert p.pose[1] == pytest.approx(2.0 + 0.2 + 1.5 - 0.07 * 2 / math.pi, abs=0.03)
    assert (p.id, p.type, p.source, p.t) == ("unknown", "person", "lidar", 1.0)
    assert 0.09 < p.c_type <= 0.18
    assert out.header.frame_id == "world" and out.header.stamp == 1.0
    # the laser's y error (legs side by side) becomes the world's x error after a 90-degree turn
    assert p.pose_err[0] > p.pose_err[1]
    assert p.pose_err[2] == -1.0


def test_without_odometry_the_scan_is_rejected_unless_allowed() -> None:
    w = LidarWorker(config())
    with pytest.raises(Rejected) as err:
        w.on_scan(person_scan(1.5, 0.0))
    assert err.value.reason == "no_odometry"
    w = LidarWorker(config(require_odometry=False))
    out = w.on_scan(person_scan(1.5, 0.0))
    assert out is not None and out.objects[0].pose[0] == pytest.approx(1.5 - 0.07 * 2 / math.pi, abs=0.03)


def test_odometry_too_old_is_not_used() -> None:
    w = LidarWorker(config())
    w.on_odometry(odom(0.0, 0.0, 0.0, 0.0))
    with pytest.raises(Rejected, match="no_odometry"):
        w.on_scan(person_scan(1.5, 0.0, t=2.0))


def test_bad_scans_are_rejected_by_reason() -> None:
    w = LidarWorker(config(require_odometry=False))
    good = person_scan(1.5, 0.0)
    cases = {
        "wrong_frame": person_scan(1.5, 0.0, frame="camera"),
        "bad_geometry": msgspec.structs.replace(good, angle_increment=math.nan),
        "empty_scan": msgspec.structs.replace(good, ranges=Array.from_numpy(np.zeros(0, np.float32))),
        "malformed": msgspec.structs.replace(
            good, ranges=Array(dtype="float32", shape=(768,), data=b"\0" * 10)
        ),
        "bad_ranges": msgspec.structs.replace(good, ranges=Array.from_numpy(np.zeros((2, 3), np.float32))),
        "bad_stamp": msgspec.structs.replace(good, header=Header(stamp=math.inf, frame_id="laser")),
    }
    for reason, scan in cases.items():
        with pytest.raises(Rejected) as err:
            w.on_scan(scan)
        assert err.value.reason == reason
    range_swap = msgspec.structs.replace(good, range_min=30.0)
    with pytest.raises(Rejected, match="range_max"):
        w.on_scan(range_swap)
    # all NaN: a scan with nothing in it, not an error
    nan = msgspec.structs.replace(good, ranges=Array.from_numpy(np.full(768, np.nan, np.float32)))
    assert w.on_scan(nan) is None
    assert w.counts["empty_scans"] == 1


def test_pose_history_rejects_bad_odometry() -> None:
    h = PoseHistory("world", max_age=0.5)
    with pytest.raises(Rejected, match="odom_wrong_frame"):
        h.add(odom(1.0, 0, 0, 0, frame="odom"))
    with pytest.raises(Rejected, match="odom_not_finite"):
        h.add(odom(1.0, math.nan, 0, 0))
    h.add(odom(1.0, 1, 0, 0))
    h.add(odom(2.0, 2, 0, 0))
    with pytest.raises(Rejected, match="odom_time_backwards"):
        h.add(odom(1.5, 0, 0, 0))
    assert h.latest_at(1.9, 1.0) == (1, 0, 0)
    assert h.latest_at(1.9, 0.5) is None  # too old
    assert h.latest_at(2.0, 0.5) == (2, 0, 0)
    assert h.latest_at(0.9, 0.5) is None
    with pytest.raises(Rejected, match="beyond any map"):
        h.add(odom(3.0, 1e308, 0, 0))


def test_a_jump_back_beyond_the_horizon_restarts_the_history() -> None:
    resets = []
    h = PoseHistory("world", max_age=0.5, horizon=10.0, on_reset=lambda: resets.append(1))
    h.add(odom(1e12, 9, 9, 0))  # a corrupt far-future stamp: every later pose looked "backwards"
    with pytest.raises(Rejected, match="odom_time_backwards"):
        h.add(odom(1e12 - 5.0, 0, 0, 0))  # within the horizon: out of order
    h.add(odom(1.0, 1, 0, 0))
    h.add(odom(1.1, 2, 0, 0))
    assert resets == [1] and h.latest_at(1.1, 0.5) == (2, 0, 0) and h.at(1e12) is None


def test_ros2_cdr_scan_decodes_and_bad_cdr_is_a_message_error() -> None:
    ranges = np.arange(201, dtype=np.float32)
    msg = LaserScan(
        header=Header(stamp=3.5, frame_id="laser"),
        angle_min=-1.0,
        angle_increment=0.01,
        range_min=0.05,
        range_max=20.0,
        ranges=Array.from_numpy(ranges),
    )
    scan = ros2_scan_to_message(ros2_scan_cdr(msg))
    assert scan.header.stamp == 3.5 and scan.header.frame_id == "laser"
    assert np.array_equal(scan.ranges.to_numpy(), ranges)
    with pytest.raises(MessageError, match="CDR"):
        ros2_scan_to_message(b"\x00\x01\x00\x00garbage")


def test_surface_offset_moves_the_person_to_the_legs_centres() -> None:
    # legs of 7 cm radius seen at their near side: the centroid lies 2r/pi in front of the centre
    plain = LidarWorker(config(require_odometry=False)).on_scan(person_scan(1.5, 0.0))
    w = LidarWorker(config(require_odometry=False, surface_offset=0.07 * 2 / math.pi))
    out = w.on_scan(person_scan(1.5, 0.0))
    assert out is not None and plain is not None
    moved = out.objects[0].pose[0] - plain.objects[0].pose[0]
    assert moved == pytest.approx(0.07 * 2 / math.pi, abs=1e-3)  # along the bearing (here +x)
    assert abs(out.objects[0].pose[0] - 1.5) < abs(plain.objects[0].pose[0] - 1.5) / 3
    from components.lidar_legs_cpp.settings import OutputSection

    with pytest.raises(msgspec.ValidationError, match="surface_offset"):
        msgspec.convert({"surface_offset": -0.1}, OutputSection)
