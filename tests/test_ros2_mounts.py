"""`mmr ros2 mounts`: a ROS 2 robot's /tf_static (a laser, a camera with its optical frame) composed into
the mounts of etc/lidar_legs.toml and etc/vision.toml, from a ROS 2 bag and live over Zenoh; the settings
it prints load into the configs; frames that do not connect are named."""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from components.lidar_legs_cpp.settings import LidarLegsConfig
from components.vision.settings import VisionConfig
from mmr.cli import main
from mmr.config import key_values, load
from mmr.ros2 import encode_cdr, ros_header, typestore
from mmr.tf import TransformError, TransformTree, camera_body, camera_setting, laser_setting, matrix, mount_of
from mmr.transport import Transport, TransportConfig

ROOT = Path(__file__).resolve().parents[1]
T = typestore().types


def quaternion(yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0) -> tuple[float, float, float, float]:
    """(x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


# A robot's URDF as robot_state_publisher puts it on /tf_static: a laser turned backwards, a camera on a
# mast looking 0.3 rad down, and its colour optical frame (realsense-ros: camera_link -> optical).
ROBOT = [
    ("base_footprint", "base_link", (0.0, 0.0, 0.05), quaternion()),
    ("base_link", "base_scan", (0.2, 0.0, 0.18), quaternion(yaw=math.pi)),
    ("base_link", "camera_link", (0.1, 0.02, 1.0), quaternion(pitch=0.3)),
    ("camera_link", "camera_color_optical_frame", (0.0, -0.015, 0.0),
     quaternion(yaw=-math.pi / 2, roll=-math.pi / 2)),
    ("map", "odom", (3.0, 1.0, 0.0), quaternion(yaw=0.5)),  # another tree: not the robot's
]


def tf_message(transforms=ROBOT) -> bytes:
    stamped = []
    for parent, child, (x, y, z), (qx, qy, qz, qw) in transforms:
        stamped.append(T["geometry_msgs/msg/TransformStamped"](
            header=ros_header(1_700_000_000.0, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z),
                rotation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw))))
    return encode_cdr(T["tf2_msgs/msg/TFMessage"](transforms=stamped), "tf2_msgs/msg/TFMessage")


def tree() -> TransformTree:
    t = TransformTree()
    for parent, child, xyz, q in ROBOT:
        t.add(parent, child, matrix(xyz, q))
    return t


def test_the_chains_compose_into_the_sensors_mounts() -> None:
    laser = mount_of(tree().between("base_link", "base_scan"))
    assert (laser.x, laser.y, laser.z) == pytest.approx((0.2, 0.0, 0.18))
    assert abs(laser.yaw) == pytest.approx(math.pi)
    camera = mount_of(tree().between("base_link", "camera_link"))
    assert (camera.x, camera.y, camera.z, camera.yaw, camera.pitch, camera.roll) == pytest.approx(
        (0.1, 0.02, 1.0, 0.0, 0.3, 0.0), abs=1e-9)
    # from the optical frame: the body's axes again, 1.5 cm to its right along the pitched camera's y
    optical, turned = camera_body(tree().between("base_link", "camera_color_optical_frame"),
                                  "camera_color_optical_frame")
    from_optical = mount_of(optical)
    assert turned
    turned_angles = (from_optical.yaw, from_optical.pitch, from_optical.roll)
    assert turned_angles == pytest.approx((0.0, 0.3, 0.0), abs=1e-9)
    assert (from_optical.x, from_optical.y, from_optical.z) == pytest.approx((0.1, 0.005, 1.0), abs=1e-9)
    # names as TF gives them, with a leading slash, are the same frames
    assert np.allclose(tree().between("/base_link", "/base_scan"), tree().between("base_link", "base_scan"))
    # up the tree and down again: base_link seen from the footprint's child is 5 cm lower
    assert tree().between("base_link", "base_footprint")[2, 3] == pytest.approx(-0.05)


def test_the_printed_settings_load_into_the_components_configs() -> None:
    laser = mount_of(tree().between("base_link", "base_scan"))
    lidar = load(ROOT / "etc" / "lidar_legs.toml", LidarLegsConfig,
                 key_values([laser_setting(laser)], "--set", ""))
    assert lidar.laser.mount[0] == pytest.approx(0.2)
    assert abs(lidar.laser.mount[3]) == pytest.approx(math.pi, 1e-3)
    camera = mount_of(tree().between("base_link", "camera_link"))
    vision = load(ROOT / "etc" / "vision.toml", VisionConfig,
                  key_values([camera_setting(camera)], "--set", ""))
    m = vision.camera.mount
    assert (m.x, m.y, m.z, m.pitch) == pytest.approx((0.1, 0.02, 1.0, 0.3))


def test_frames_that_do_not_connect_or_do_not_exist_are_named() -> None:
    with pytest.raises(TransformError, match="two unconnected trees"):
        tree().between("base_link", "odom")
    with pytest.raises(TransformError, match=r"no frame 'laser' .*frames: base_footprint, base_link, "):
        tree().between("base_link", "laser")
    with pytest.raises(TransformError, match="not a rigid motion"):
        matrix((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 2.0))
    with pytest.raises(TransformError, match="not a rigid motion"):
        matrix((math.nan, 0.0, 0.0), quaternion())


def test_mounts_from_a_ros2_bag(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from rosbags.rosbag2 import Writer

    bag = tmp_path / "robot"
    with Writer(bag, version=9) as writer:
        conn = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=typestore())
        writer.write(conn, 1, tf_message())
    argv = ["ros2", "mounts", "--bag", str(bag), "--laser", "base_scan",
            "--camera", "camera_color_optical_frame"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "--set 'laser.mount=[0.2, 0, 0.18, 3.1416]'" in out
    assert ("--set 'camera.mount={ x = 0.1, y = 0.005, z = 1, yaw = 0, pitch = 0.3, roll = 0 }'" in out
            and "turned from the optical frame" in out)
    assert main(["ros2", "mounts", "--bag", str(bag)]) == 0  # no frame asked: the frames there
    listed = capsys.readouterr().out
    assert "frames: base_footprint, base_link, base_scan, camera_color_optical_frame" in listed
    assert main([*argv[:4], "--laser", "laser"]) == 2
    assert "no frame 'laser'" in capsys.readouterr().err
    # a camera on a head whose pan joint moves on /tf: the mount is only its last pose, and it is said
    head = tmp_path / "head"
    with Writer(head, version=9) as writer:
        static = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=typestore())
        moving = writer.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=typestore())
        writer.write(static, 1, tf_message([ROBOT[0], ("base_link", "pan", (0.0, 0.0, 1.0), quaternion()),
                                            ("tilt", "camera_link", (0.05, 0.0, 0.0), quaternion())]))
        for i in range(3):
            pan = ("pan", "tilt", (0.0, 0.0, 0.1), quaternion(yaw=0.1 * i))
            laser = ("base_link", "base_scan", (0.2, 0.0, 0.18), quaternion())  # fixed, but on /tf
            writer.write(moving, 2 + i, tf_message([pan, laser]))
    assert main(["ros2", "mounts", "--bag", str(head), "--camera", "camera_link", "--laser",
                 "base_scan"]) == 0
    said = capsys.readouterr()
    assert "yaw = 0.2" in said.out and said.err.count("joints that move") == 1  # the laser's is fixed
    assert "(tilt, on /tf)" in said.err and 'mount.tf_key="tf"' in said.err


def test_mounts_live_from_the_bridges_keys(runtime_port: int, capsys: pytest.CaptureFixture) -> None:
    done = threading.Event()

    def bridge() -> None:  # what zenoh-bridge-ros2dds forwards of /tf_static and /tf
        with Transport(TransportConfig(port=runtime_port)) as tr:
            static, dynamic = tr.publisher("tf_static"), tr.publisher("tf")
            while not done.is_set():
                static.put(tf_message(ROBOT[:3]))
                dynamic.put(tf_message(ROBOT[3:4]))
                time.sleep(0.1)

    sender = threading.Thread(target=bridge)
    sender.start()
    try:
        code = main(["ros2", "mounts", "--port", str(runtime_port), "--wait", "1.5", "--camera",
                     "camera_color_optical_frame", "--json"])
    finally:
        done.set()
        sender.join()
    import json

    assert code == 0
    got = json.loads(capsys.readouterr().out)["camera"]
    assert got["from_optical"] and np.allclose([got["mount"][k] for k in ("x", "y", "z", "pitch")],
                                               [0.1, 0.005, 1.0, 0.3])


def test_a_camera_looking_straight_down_and_an_upside_down_laser(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture) -> None:
    from rosbags.rosbag2 import Writer

    # at pitch 90 degrees only yaw - roll is defined: the mount keeps the roll 0 and the same rotation
    for yaw in (0.5, 2.0, -1.0):
        down = matrix((0.0, 0.0, 1.5), quaternion(yaw=yaw, pitch=math.pi / 2))
        m = mount_of(down)
        assert (m.yaw, m.pitch, m.roll) == pytest.approx((yaw, math.pi / 2, 0.0), abs=1e-6)
        again = matrix((0.0, 0.0, 1.5), quaternion(m.yaw, m.pitch, m.roll))
        assert np.allclose(again, down, atol=1e-6)
    # a laser mounted with its z axis down mirrors its scans: no mount says that, so none is printed
    bag = tmp_path / "flipped"
    with Writer(bag, version=9) as writer:
        conn = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=typestore())
        writer.write(conn, 1, tf_message([("base_link", "laser", (0.1, 0.0, 0.3), quaternion(roll=math.pi))]))
    assert main(["ros2", "mounts", "--bag", str(bag), "--laser", "laser"]) == 2
    captured = capsys.readouterr()
    assert "upside down" in captured.err and "--set" not in captured.out
    assert main(["ros2", "mounts", "--wait", "0", "--laser", "laser"]) == 2  # live needs time to listen
