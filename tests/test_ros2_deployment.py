"""`etc/ros2_robot.toml` as a ROS 2 robot runs it: the launcher starts the adapters and the real components
as processes (their shared configs adjusted by the entries' `--set` args), a ROS 2 robot's topics arrive
in CDR on the keys zenoh-bridge-ros2dds gives them (/scan, /odom, the camera's colour, aligned depth and
info: a real Kinect frame), and the MPI fuses the laser's person and the camera's chairs in the world."""

from __future__ import annotations

import math
import time
from pathlib import Path

import msgspec
import numpy as np
import pytest
from support import wait_for

from mmr import messages
from mmr.deployment import load_deployment
from mmr.launcher import Launcher
from mmr.messages import FusedSet
from mmr.transport import TransportConfig
from tests.test_lidar_worker import person_scan, ros2_scan_cdr
from tests.test_ros2_odometry import ros2_odometry
from tests.test_ros2_rgbd import ros2_image, ros2_info

ROOT = Path(__file__).resolve().parents[1]
TUM = ROOT.parent / "shared" / "data" / "rgbd" / "tum_rgbd_desk_chairs"
MODEL = ROOT / "models" / "ssd_mobilenetv2_oidv4.onnx"


@pytest.mark.slow
@pytest.mark.skipif(not (TUM.is_dir() and MODEL.is_file()),
                    reason=f"needs the TUM frame in {TUM} and the detector model (make setup)")
def test_a_ros2_robots_topics_through_the_ros2_deployment(tmp_path: Path, runtime_port: int) -> None:
    from components.vision import _vision

    dep, where = load_deployment(ROOT / "etc" / "ros2_robot.toml")
    # the graph agent's file would land in out/; what reaches it is tested in test_dsr_mpi_pipeline
    dep = msgspec.structs.replace(dep, component=[e for e in dep.component if e.name != "dsr_bridge"])
    rgb = _vision.read_image(str(TUM / "TUM_color.png"))
    metres = _vision.read_depth(str(TUM / "TUM_depth.png")).astype(np.float32) / 5000.0  # TUM: 5000/m
    metres[metres == 0] = np.nan  # no return, as 32FC1 drivers give it
    with Launcher((dep, where), transport=TransportConfig(port=runtime_port), log_dir=tmp_path) as launcher:
        assert launcher.wait_running(90), launcher.status()
        tr = launcher.transport
        assert tr is not None
        sets: list[FusedSet] = []
        tr.subscriber("robot/mpi/objects", lambda s: sets.append(messages.decode(s.payload.to_bytes(),
                                                                                 FusedSet)))
        pubs = {name: tr.publisher(key) for name, key in (
            ("odom", "odom"), ("scan", "scan"), ("info", "camera/camera/color/camera_info"),
            ("color", "camera/camera/color/image_raw"),
            ("depth", "camera/camera/aligned_depth_to_color/image_raw"))}
        wait_for(lambda: all(p.matching_status.matching for p in pubs.values()), 10, "the bridge's keys")
        pubs["info"].put(ros2_info(525.0, 525.0, 319.5, 239.5, 640, 480))
        t0 = 1_700_000_000.0  # a ROS clock: seconds since 1970, as a robot's stamps are
        for i in range(60):  # 3 s: odometry and scans at 20 Hz, the camera at 2 Hz
            t = t0 + 0.05 * i
            pubs["odom"].put(ros2_odometry(t, 0.0, 0.0, 0.0))
            pubs["scan"].put(ros2_scan_cdr(person_scan(0.3, 2.5, t=t + 0.01, frame="base_scan")))
            if i % 10 == 5:
                pubs["color"].put(ros2_image(rgb, "rgb8", t + 0.01))
                pubs["depth"].put(ros2_image(metres, "32FC1", t + 0.015))
            time.sleep(0.05)

        def fused(kind: str) -> list:
            return [o for o in sets[-1].objects if o.type == kind] if sets else []

        wait_for(lambda: fused("person") and fused("chair"), 20,
                 f"a fused person and chair; last set: {sets[-1] if sets else None}")
        (person,) = fused("person")
        assert math.hypot(person.pose[0] - 0.3, person.pose[1] - 2.5) < 0.15  # where the laser saw him
        assert all(1.0 < c.pose[0] < 4.0 and abs(c.pose[1]) < 1.0 for c in fused("chair"))  # the Kinect's

        def counted(component: str, counter: str) -> int:
            return launcher.book.view(f"robot/status/{component}").counters.get(counter, 0)

        wait_for(lambda: counted("lidar", "received_ros2") == 60, 5, "every scan counted by the LIDAR")
        wait_for(lambda: counted("ros2_rgbd", "frames") == 6, 5, "every camera pair made a frame")
        assert not launcher.book.view("robot/status/ros2_rgbd").rejected_by
        wait_for(lambda: counted("vision", "frames") == 6, 5, "every frame through the detector")
