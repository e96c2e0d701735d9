"""The LIDAR component as its own process over real Zenoh: mmr and ROS 2 (CDR) scans and odometry in,
persons in the world frame out; malformed and bad scans rejected by reason while good ones still flow;
a clean stop on SIGINT."""

from __future__ import annotations

import math
import signal
import time
from pathlib import Path

import msgspec
import numpy as np
import pytest
from support import PortPool, Watcher, wait_for

from components.lidar_legs_cpp.settings import LidarLegsConfig
from mmr import messages
from mmr.config import load
from mmr.messages import Header, Odometry
from mmr.transport import Transport, TransportConfig
from tests.test_lidar_worker import person_scan, ros2_scan_cdr

ROOT = Path(__file__).resolve().parents[1]
_PORTS = PortPool(17200, 17299)  # the LIDAR tests' Zenoh ports


@pytest.fixture
def lidar_port() -> int:
    return _PORTS.take()


def test_component_detects_persons_from_both_inputs_and_counts_bad_ones(
    tmp_path: Path, lidar_port: int, spawn
) -> None:
    text = (ROOT / "etc" / "lidar_legs.toml").read_text()
    text = text.replace(
        'robot = "robot"', f'robot = "rl"\nheartbeat_period = 0.2\n\n[transport]\nport = {lidar_port}'
    )
    text = text.replace('ros2_key = ""', 'ros2_key = "rl_bridge/scan"')
    config = tmp_path / "lidar_legs.toml"
    config.write_text(text)
    with Transport(TransportConfig(port=lidar_port), role="spoke") as tr:
        watch = Watcher(tr, "rl/objects/lidar", "rl/status/lidar")
        objects = watch.received
        proc = spawn("components.lidar_legs_cpp", config)
        wait_for(lambda: watch.status is not None and watch.status.state == "running", 30,
                 "the component to run")
        odom_pub, scan_pub, cdr_pub = (
            tr.publisher("rl/odom"),
            tr.publisher("rl/sensors/laser/front"),
            tr.publisher("rl_bridge/scan"),
        )
        wait_for(
            lambda: all(p.matching_status.matching for p in (odom_pub, scan_pub, cdr_pub)), 5, "matching"
        )

        good = person_scan(1.5, 0.0, t=1.0)
        for i in range(10):  # the robot at (2, 1) facing +x; odometry at 20 Hz
            odom_pub.put(
                messages.encode(
                    Odometry(header=Header(stamp=0.5 + 0.05 * i, frame_id="world"), x=2.0, y=1.0, yaw=0.0)
                )
            )
        time.sleep(0.2)
        scan_pub.put(b"\x93\x01\x02")  # not a message
        scan_pub.put(messages.encode(person_scan(1.5, 0.0, t=1.0, frame="camera")))  # wrong frame
        scan_pub.put(messages.encode(person_scan(1.5, 0.0, t=9.0)))  # no odometry that late
        nan = messages.Array.from_numpy(np.full(768, np.nan, np.float32))
        scan_pub.put(messages.encode(msgspec.structs.replace(good, ranges=nan)))
        cdr_pub.put(b"\x00\x01\x00\x00truncated")
        scan_pub.put(messages.encode(good))
        cdr_pub.put(ros2_scan_cdr(person_scan(2.5, 0.0, t=0.9)))
        wait_for(lambda: len(objects) >= 2, 10, "persons from both inputs")
        # a status counts a ROS 2 scan as received before its person is counted: wait for both
        wait_for(
            lambda: (
                watch.status.counters.get("received_ros2", 0) >= 2
                and watch.status.counters["rejected"] >= 4
                and watch.status.counters.get("persons", 0) >= 2
            ),
            5,
            "the counters",
        )
        with watch.lock:
            xs = sorted(o.objects[0].pose[0] for o in objects)
        assert len(xs) == 2
        # persons 1.5 m and 2.5 m ahead of a robot at x = 2: the legs are seen at their near side (the
        # centroid 2r/pi in front of a leg's centre) and the config's surface_offset moves them back. The
        # visible arc is a little under a half circle, so its centroid lies about 0.012 m nearer still
        # (3.483 measured for the first, against 3.495 expected); the tolerance, half the config's 0.04 m,
        # makes a component not applying the offset (3.443) fail.
        offset = load(config, LidarLegsConfig).output.surface_offset
        assert xs[0] == pytest.approx(2.0 + 1.5 - 0.07 * 2 / math.pi + offset, abs=0.02)
        assert xs[1] == pytest.approx(2.0 + 2.5 - 0.07 * 2 / math.pi + offset, abs=0.02)
        assert all(o.objects[0].pose[1] == pytest.approx(1.0, abs=0.03) for o in objects)
        assert all(o.header.frame_id == "world" and o.objects[0].type == "person" for o in objects)
        s = watch.status
        assert s.rejected == {"malformed": 1, "wrong_frame": 1, "no_odometry": 1, "malformed_ros2": 1}, (
            s.rejected
        )
        assert s.counters["scans"] == 3 and s.counters["empty_scans"] == 1 and s.counters["persons"] == 2

        proc.proc.send_signal(signal.SIGINT)
        assert proc.proc.wait(15) == 0, proc.output()


def test_a_ros_bag_replayed_drives_the_component_as_a_laser_would(
    tmp_path: Path, lidar_port: int, spawn, capsys: pytest.CaptureFixture[str]
) -> None:
    # `mmr replay BAG --laser-topic /scan --fixed-odom`: recorded data through the running component
    from mmr.cli import main
    from tests.test_lidar_detect_bag import write_ros2_bag

    bag = tmp_path / "walk"
    inc = 4.71238898 / 768
    write_ros2_bag(bag, [(100.0 + 0.05 * i, person_scan(1.2 + 0.02 * i, 0.4).ranges.to_numpy(), inc)
                         for i in range(20)])
    assert main(["replay", str(bag), "--port", str(lidar_port)]) == 2  # a bag needs its topic named
    assert "give --laser-topic (its LaserScan topics: /scan)" in capsys.readouterr().err
    text = (ROOT / "etc" / "lidar_legs.toml").read_text()
    text = text.replace(
        'robot = "robot"', f'robot = "rb"\nheartbeat_period = 0.2\n\n[transport]\nport = {lidar_port}'
    )
    config = tmp_path / "lidar_legs.toml"
    config.write_text(text)
    with Transport(TransportConfig(port=lidar_port), role="spoke") as tr:
        watch = Watcher(tr, "rb/objects/lidar", "rb/status/lidar")
        spawn("components.lidar_legs_cpp", config)
        wait_for(lambda: watch.status is not None and watch.status.state == "running", 30,
                 "the component to run")
        time.sleep(0.5)  # its subscriptions reach the replay's session
        assert main(["replay", str(bag), "--laser-topic", "/scan", "--laser-key", "rb/sensors/laser/front",
                     "--fixed-odom", "rb/odom", "--port", str(lidar_port), "--speed", "2"]) == 0
        wait_for(lambda: watch.status is not None and watch.status.counters.get("scans", 0) == 20, 10,
                 "every scan detected")
        persons = [o for msg in watch.received for o in msg.objects]
        assert len(persons) >= 18 and {msg.header.stamp for msg in watch.received} <= {
            100.0 + 0.05 * i for i in range(20)}
        # the laser sits at its mount on a robot at the origin: the person 1.2-1.6 m ahead, 0.4 m left
        assert all(1.1 < o.pose[0] < 1.75 and 0.25 < o.pose[1] < 0.55 for o in persons), persons[:3]
        assert not watch.status.rejected
