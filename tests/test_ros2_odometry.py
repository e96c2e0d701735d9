"""The ROS 2 odometry adapter over real Zenoh: nav_msgs/msg/Odometry in CDR (as zenoh-bridge-ros2dds
publishes it) becomes mmr Odometry on <robot>/odom; with the LIDAR's ROS 2 scan input, a ROS 2 robot's
own topics put its persons in the world frame."""

from __future__ import annotations

import math
import time
from pathlib import Path

import msgspec
import numpy as np
import pytest
from support import Watcher, wait_for

from components.lidar_legs_cpp.component import LidarLegs
from components.lidar_legs_cpp.settings import LidarLegsConfig
from components.ros2_odometry.component import Ros2Odometry, Ros2OdometryConfig
from mmr import messages
from mmr.config import load
from mmr.messages import Odometry
from mmr.ros2 import encode_cdr, typestore
from mmr.transport import Transport, TransportConfig
from tests.test_lidar_worker import person_scan, ros2_scan_cdr

ROOT = Path(__file__).resolve().parents[1]


def ros2_odometry(t: float, x: float, y: float, yaw: float, frame: str = "odom", vx: float = 0.0) -> bytes:
    T = typestore().types
    sec = math.floor(t)
    vec = T["geometry_msgs/msg/Vector3"]
    msg = T["nav_msgs/msg/Odometry"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=sec, nanosec=round((t - sec) * 1e9)), frame_id=frame),
        child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                              w=math.cos(yaw / 2))),
            covariance=np.zeros(36)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=vec(x=vx, y=0.0, z=0.0),
                                               angular=vec(x=0.0, y=0.0, z=0.1)),
            covariance=np.zeros(36)),
    )
    return encode_cdr(msg, "nav_msgs/msg/Odometry")


def _odometry_key_watch(tr: Transport, key: str) -> list[Odometry]:
    got: list[Odometry] = []
    tr.subscriber(key, lambda s: got.append(messages.decode(s.payload.to_bytes(), Odometry)))
    return got


def test_ros2_odometry_becomes_the_robots_and_bad_messages_are_named(runtime_port: int) -> None:
    cfg = load(ROOT / "etc" / "ros2_odometry.toml", Ros2OdometryConfig)
    cfg = msgspec.structs.replace(
        cfg, component=msgspec.structs.replace(cfg.component, robot="r2", heartbeat_period=0.2),
        input=msgspec.structs.replace(cfg.input, key="r2_bridge/odom"),
        transport=TransportConfig(port=runtime_port))
    with Transport(TransportConfig(port=runtime_port), role="spoke") as tr, Ros2Odometry(cfg) as adapter:
        got = _odometry_key_watch(tr, "r2/odom")
        pub = tr.publisher("r2_bridge/odom")
        wait_for(lambda: pub.matching_status.matching, 5, "the adapter's subscription")
        pub.put(ros2_odometry(12.25, 2.0, -1.0, 0.5, vx=0.3))
        pub.put(b"\x00\x01\x00\x00truncated")
        pub.put(ros2_odometry(12.30, 2.0, -1.0, 0.5, frame="map"))
        pub.put(ros2_odometry(12.35, math.nan, -1.0, 0.5))
        pub.put(ros2_odometry(12.40, 2.1, -1.0, -2.5))
        wait_for(lambda: len(got) == 2 and adapter.status().counters["rejected"] == 3, 5, "two poses out")
        first, second = got
        assert first.header.frame_id == "world" and first.header.stamp == pytest.approx(12.25)
        assert (first.x, first.y) == (2.0, -1.0) and first.yaw == pytest.approx(0.5)
        assert first.vx == pytest.approx(0.3) and first.vyaw == pytest.approx(0.1)
        assert second.yaw == pytest.approx(-2.5) and second.header.seq > first.header.seq
        assert adapter.status().rejected == {"malformed_ros2": 1, "wrong_frame": 1, "odom_not_finite": 1}


def test_a_ros2_robots_own_scan_and_odometry_place_its_persons_in_the_world(runtime_port: int) -> None:
    odo = load(ROOT / "etc" / "ros2_odometry.toml", Ros2OdometryConfig)
    odo = msgspec.structs.replace(odo, input=msgspec.structs.replace(odo.input, key="r3_bridge/odom"),
                                  component=msgspec.structs.replace(odo.component, robot="r3"),
                                  transport=TransportConfig(port=runtime_port))
    lid = load(ROOT / "etc" / "lidar_legs.toml", LidarLegsConfig)
    lid = msgspec.structs.replace(lid, input=msgspec.structs.replace(lid.input, ros2_key="r3_bridge/scan"),
                                  component=msgspec.structs.replace(lid.component, robot="r3"),
                                  transport=TransportConfig(port=runtime_port))
    with Transport(TransportConfig(port=runtime_port), role="spoke") as tr, Ros2Odometry(odo), LidarLegs(lid):
        watch = Watcher(tr, "r3/objects/lidar", "r3/status/lidar")
        odom, scans = tr.publisher("r3_bridge/odom"), tr.publisher("r3_bridge/scan")
        wait_for(lambda: odom.matching_status.matching and scans.matching_status.matching, 5, "matching")
        for i in range(5):  # the robot at (1, 2), facing +y: its laser's x axis is the world's y
            odom.put(ros2_odometry(20.0 + 0.05 * i, 1.0, 2.0, math.pi / 2))
        time.sleep(0.3)  # the poses reach the LIDAR through the adapter
        scans.put(ros2_scan_cdr(person_scan(1.5, 0.0, t=20.2)))
        wait_for(lambda: len(watch.received) == 1, 10, "the person")
        (person,) = watch.received[0].objects
        # 1.5 m ahead of the laser (plus the surface offset, less the arc's near side, as the LIDAR's
        # own test measures) is 1.5 m along the world's +y from the robot
        assert person.pose[0] == pytest.approx(1.0, abs=0.03)
        assert person.pose[1] == pytest.approx(2.0 + 1.5, abs=0.05)
