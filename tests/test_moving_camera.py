"""A camera that moves on the robot (a head's pan and tilt): the robot's /tf and /tf_static kept over time
(`mmr.tf.TransformBuffer`, interpolated at a stamp), the ROS 2 camera adapter's frames carrying the
camera's pose at their stamp (`[mount]`), and the vision component placing objects with that pose instead
of its fixed `[camera] mount`; over real Zenoh, the real TUM frame seen by a head turned to the left puts
its chairs to the robot's left."""

from __future__ import annotations

import math
from pathlib import Path

import msgspec
import numpy as np
import pytest
from support import Watcher, wait_for
from test_ros2_mounts import quaternion
from test_ros2_rgbd import frames_vision, ros2_image, ros2_info

from components.ros2_rgbd.component import CameraAdapter, Ros2Rgbd, Ros2RgbdConfig
from components.vision.objects import VisionWorker
from components.vision.settings import VisionConfig
from components.vision.synthetic import pixel_box, render
from mmr import messages as m
from mmr.component import Rejected
from mmr.config import load
from mmr.ros2 import decode_cdr, encode_cdr, ros_header, typestore
from mmr.tf import TransformBuffer, TransformError, mount_of
from mmr.transport import Transport, TransportConfig

ROOT = Path(__file__).resolve().parents[1]
TUM = ROOT.parent / "shared" / "data" / "rgbd" / "tum_rgbd_desk_chairs"
MODEL = ROOT / "models" / "ssd_mobilenetv2_oidv4.onnx"
T = typestore().types

# A head on a torso: base_link -> torso (fixed) -> head_pan (moving: yaw) -> camera_link (fixed) -> the
# colour optical frame (fixed, realsense-ros' turn)
STATIC = [
    ("base_link", "torso", (0.0, 0.0, 0.8), quaternion()),
    ("head_pan", "camera_link", (0.05, 0.0, 0.2), quaternion()),
    ("camera_link", "camera_color_optical_frame", (0.0, 0.0, 0.0),
     quaternion(yaw=-math.pi / 2, roll=-math.pi / 2)),
]


def tf_message(transforms, stamp: float) -> bytes:
    stamped = [T["geometry_msgs/msg/TransformStamped"](
        header=ros_header(stamp, parent), child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z),
            rotation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)))
        for parent, child, (x, y, z), (qx, qy, qz, qw) in transforms]
    return encode_cdr(T["tf2_msgs/msg/TFMessage"](transforms=stamped), "tf2_msgs/msg/TFMessage")


def pan(yaw: float, stamp: float) -> bytes:
    return tf_message([("torso", "head_pan", (0.0, 0.0, 0.3), quaternion(yaw=yaw))], stamp)


def decoded(payload: bytes) -> object:
    return decode_cdr(payload, "tf2_msgs/msg/TFMessage")


def buffer(**kw: float) -> TransformBuffer:
    b = TransformBuffer(**kw)
    b.add_message(decoded(tf_message(STATIC, 0.0)), static=True)
    return b


# --- the transforms over time ---------------------------------------------------------------------------


def test_a_moving_joint_is_interpolated_between_its_transforms() -> None:
    tf = buffer()
    tf.add_message(decoded(pan(0.0, 10.0)), static=False)
    tf.add_message(decoded(pan(0.8, 11.0)), static=False)
    mid = mount_of(tf.between("base_link", "camera_link", 10.25))
    assert mid.yaw == pytest.approx(0.2, abs=1e-9)
    assert (mid.x, mid.y, mid.z) == pytest.approx((0.05 * math.cos(0.2), 0.05 * math.sin(0.2), 1.3))
    # a little after the newest transform: the newest; too far after, or before the history: named
    assert mount_of(tf.between("base_link", "camera_link", 11.05)).yaw == pytest.approx(0.8)
    with pytest.raises(TransformError, match=r"'torso' -> 'head_pan' at t=11\.500: its newest transform"):
        tf.between("base_link", "camera_link", 11.5)
    with pytest.raises(TransformError, match="before its oldest transform"):
        tf.between("base_link", "camera_link", 9.0)


def test_the_short_way_round_a_turn_and_a_bag_played_again() -> None:
    tf = buffer()
    tf.add_message(decoded(pan(math.pi - 0.1, 1.0)), static=False)
    tf.add_message(decoded(pan(-math.pi + 0.1, 2.0)), static=False)  # 0.2 rad on, across +-pi
    yaw = mount_of(tf.between("base_link", "head_pan", 1.5)).yaw
    assert abs(abs(yaw) - math.pi) < 1e-9  # through pi, not back through 0
    tf.add_message(decoded(pan(0.3, 0.5)), static=False)  # time goes back: the history starts anew
    assert mount_of(tf.between("base_link", "head_pan", 0.5)).yaw == pytest.approx(0.3)


def test_only_the_joints_between_the_two_frames_are_looked_up() -> None:
    # odometry that stopped publishing (or an arm that stands still) does not hold up the head camera
    tf = buffer()
    tf.add_message(decoded(tf_message([("odom", "base_link", (1.0, 0.0, 0.0), quaternion())], 5.0)),
                   static=False)
    tf.add_message(decoded(pan(0.0, 10.0)), static=False)
    tf.add_message(decoded(pan(0.4, 11.0)), static=False)
    assert mount_of(tf.between("base_link", "camera_link", 10.5)).yaw == pytest.approx(0.2)
    with pytest.raises(TransformError, match="'odom' -> 'base_link'"):  # where it is on the way, it counts
        tf.between("odom", "camera_link", 10.5)


def test_history_beyond_the_horizon_is_forgotten_and_bad_transforms_are_named() -> None:
    tf = buffer(horizon=1.0)
    for i in range(30):
        tf.add_message(decoded(pan(0.01 * i, 10.0 + 0.1 * i)), static=False)
    with pytest.raises(TransformError, match=r"before its oldest transform \(t=11\.9"):
        tf.between("base_link", "head_pan", 11.0)
    # robot_state_publisher sends every joint in one message: a broken one elsewhere leaves the head's in
    bad = tf_message([("torso", "arm", (0.0, 0.0, 0.3), (0.0, 0.0, 0.0, 0.0)),
                      ("torso", "head_pan", (0.0, 0.0, 0.3), quaternion(yaw=0.5))], 13.0)
    broken = r"'torso' -> 'arm'.*not a rigid motion.*other transforms are kept"
    with pytest.raises(TransformError, match=broken):
        tf.add_message(decoded(bad), static=False)
    assert mount_of(tf.between("base_link", "head_pan", 13.0)).yaw == pytest.approx(0.5)


# --- the adapter and the vision -----------------------------------------------------------------------------

COLOR = np.zeros((6, 8, 3), np.uint8)
DEPTH = np.full((6, 8), 1500, np.uint16)


def adapter_config(**mount: object) -> Ros2RgbdConfig:
    cfg = load(ROOT / "etc" / "ros2_rgbd.toml", Ros2RgbdConfig)
    return msgspec.structs.replace(
        cfg, output=msgspec.structs.replace(cfg.output, max_rate=0.0),
        mount=msgspec.structs.replace(cfg.mount, tf_key="tf", **mount))


def test_frames_carry_the_cameras_pose_at_their_stamp() -> None:
    cam = CameraAdapter(adapter_config())
    cam.on_info(ros2_info(10.0, 10.0, 3.5, 2.5, 8, 6))
    cam.on_color(ros2_image(COLOR, "rgb8", 10.5))
    nothing_yet = (r"no frame 'base_link' in the transforms \(frames: none yet\) \(nothing has come on 'tf' "
                   r"yet\) \(nothing has come on 'tf_static' yet\)")  # no robot's tree yet
    with pytest.raises(Rejected, match=nothing_yet) as err:
        cam.on_depth(ros2_image(DEPTH, "16UC1", 10.5))
    assert err.value.reason == "no_transform"
    cam.on_transforms(tf_message(STATIC, 0.0), static=True)
    cam.on_transforms(pan(0.0, 10.0), static=False)
    cam.on_transforms(pan(1.0, 11.0), static=False)
    cam.on_color(ros2_image(COLOR, "rgb8", 10.5))
    frame = cam.on_depth(ros2_image(DEPTH, "16UC1", 10.5))
    assert frame is not None and frame.mount is not None
    # the optical frame turned to the camera body's axes: looking along the head, 0.5 rad to the left
    assert (frame.mount.yaw, frame.mount.pitch, frame.mount.roll) == pytest.approx((0.5, 0.0, 0.0), abs=1e-9)
    assert frame.mount.z == pytest.approx(1.3)
    assert m.decode(m.encode(frame), m.RGBDFrame).mount == frame.mount
    with pytest.raises(Rejected) as err:
        cam.on_transforms(b"\x00\x01\x00\x00 not a TFMessage", static=False)
    assert err.value.reason == "malformed_ros2"
    assert cam.counts["transforms"] == 2 and cam.counts["static_transforms"] == 1


def test_a_frame_before_the_transforms_of_its_instant_waits_for_them() -> None:
    cam = CameraAdapter(adapter_config())
    cam.on_info(ros2_info(10.0, 10.0, 3.5, 2.5, 8, 6))
    cam.on_transforms(tf_message(STATIC, 0.0), static=True)
    cam.on_transforms(pan(0.0, 10.0), static=False)
    cam.on_color(ros2_image(COLOR, "rgb8", 10.05))
    assert cam.on_depth(ros2_image(DEPTH, "16UC1", 10.05)) is None  # the head's pose at 10.05: not yet
    assert cam.take_ready() == [] and cam.counts["waited_for_transforms"] == 1
    cam.on_transforms(pan(0.2, 10.1), static=False)  # the head moved on meanwhile: interpolated, not held
    (frame,) = cam.take_ready()
    assert frame.header.stamp == pytest.approx(10.05) and frame.mount.yaw == pytest.approx(0.1)
    # /tf stops: a waiting frame goes with the newest pose when the next image comes; that image, more
    # than max_extrapolation after the newest transform, is refused
    cam.on_color(ros2_image(COLOR, "rgb8", 10.15))
    assert cam.on_depth(ros2_image(DEPTH, "16UC1", 10.15)) is None
    cam.on_color(ros2_image(COLOR, "rgb8", 10.30))
    with pytest.raises(Rejected, match=r"newest transform is of t=10\.100") as err:
        cam.on_depth(ros2_image(DEPTH, "16UC1", 10.30))
    assert err.value.reason == "no_transform"
    (held,) = cam.take_ready()
    assert held.header.stamp == pytest.approx(10.15) and held.mount.yaw == pytest.approx(0.2)
    # a waiting frame whose transforms are gone (the bag played again) is refused when found out
    cam.on_color(ros2_image(COLOR, "rgb8", 10.18))
    assert cam.on_depth(ros2_image(DEPTH, "16UC1", 10.18)) is None
    cam.on_transforms(pan(0.0, 2.0), static=False)
    (late,) = cam.take_late_rejections()
    assert late.reason == "no_transform" and cam.take_ready() == []


def test_a_fixed_camera_sends_no_pose() -> None:
    cfg = load(ROOT / "etc" / "ros2_rgbd.toml", Ros2RgbdConfig)
    assert cfg.mount.tf_key == ""  # the shipped config: a camera fixed on the robot
    every_pair = msgspec.structs.replace(cfg.output, max_rate=0.0)
    cam = CameraAdapter(msgspec.structs.replace(cfg, output=every_pair))
    cam.on_info(ros2_info(10.0, 10.0, 3.5, 2.5, 8, 6))
    cam.on_color(ros2_image(COLOR, "rgb8", 1.0))
    assert cam.on_depth(ros2_image(DEPTH, "16UC1", 1.0)).mount is None


CHAIR = ((1.8, -0.25, -0.5), (2.2, 0.25, 0.1))  # camera frame: 2 m ahead, centred, below the lens


@pytest.fixture(scope="module")
def vision() -> VisionWorker:
    cfg = load(ROOT / "etc" / "vision.toml", VisionConfig)
    return VisionWorker(msgspec.structs.replace(
        cfg, camera=msgspec.structs.replace(cfg.camera, frames=False),
        output=msgspec.structs.replace(cfg.output, require_odometry=False)))


def chair_seen(vision: VisionWorker, mount: m.Pose6 | None) -> m.ObjectMsg:
    msg = m.Detections2D(
        header=m.Header(stamp=1.0, frame_id="camera"), mount=mount,
        intrinsics=m.CameraIntrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5),
        depth=m.Array.from_numpy(render([CHAIR], wall=3.5, seed=2)),
        detections=[m.Detection2D(label="Chair", score=0.9, box=pixel_box(*CHAIR, margin=0.1))])
    (obj,) = vision.on_detections(msg).objects
    return obj


def test_the_vision_places_objects_with_the_frames_own_mount(vision: VisionWorker) -> None:
    fixed = chair_seen(vision, None)  # etc/vision.toml's mount: 0.1 m ahead of the base, 1 m up, level
    assert fixed.pose[0] == pytest.approx(0.1 + 2.0 + 0.1, abs=0.1) and abs(fixed.pose[1]) < 0.05
    turned = chair_seen(vision, m.Pose6(0.0, 0.0, 1.0, math.pi / 2, 0.0, 0.0))  # a head turned to the left
    assert turned.pose[1] == pytest.approx(fixed.pose[0] - 0.1, abs=0.02) and abs(turned.pose[0]) < 0.05
    assert turned.pose[2] == pytest.approx(fixed.pose[2], abs=0.02)
    # a head tilted down: the frame's mount acts as a configured mount of that pitch does (the box is
    # made upright with the robot's up in the camera frame, so it is not the level box turned)
    tilted_mount = {"x": 0.1, "y": 0.0, "z": 1.0, "yaw": 0.2, "pitch": 0.3, "roll": 0.05}
    tilted = chair_seen(vision, m.Pose6(**tilted_mount))
    cfg = vision.config
    configured = VisionWorker(msgspec.structs.replace(cfg, camera=msgspec.structs.replace(
        cfg.camera, mount=msgspec.convert(tilted_mount, type(cfg.camera.mount)))))
    reference = chair_seen(configured, None)
    assert tilted.pose == pytest.approx(reference.pose)
    assert tilted.pose_err == pytest.approx(reference.pose_err)
    assert abs(tilted.pose[2] - fixed.pose[2]) > 0.1  # and the pitch did move it
    with pytest.raises(Rejected) as err:
        chair_seen(vision, m.Pose6(0.0, 0.0, math.nan, 0.0, 0.0, 0.0))
    assert err.value.reason == "bad_mount"


# --- over Zenoh -----------------------------------------------------------------------------------------


@pytest.mark.skipif(not (TUM.is_dir() and MODEL.is_file()),
                    reason=f"needs the TUM frame in {TUM} and the detector model (make setup)")
def test_a_head_turned_left_sees_the_tum_chairs_on_the_robots_left(runtime_port: int) -> None:
    from components.vision import _vision
    from components.vision.objects import VisionObjects

    tport = TransportConfig(port=runtime_port)
    ada = load(ROOT / "etc" / "ros2_rgbd.toml", Ros2RgbdConfig)
    ada = msgspec.structs.replace(
        ada, component=msgspec.structs.replace(ada.component, robot="r7", heartbeat_period=0.2),
        input=msgspec.structs.replace(ada.input, depth_scale=5000.0), transport=tport,
        mount=msgspec.structs.replace(ada.mount, tf_key="tf"))
    vis = frames_vision("r7", tport)
    rgb = _vision.read_image(str(TUM / "TUM_color.png"))
    depth = _vision.read_depth(str(TUM / "TUM_depth.png"))
    with Transport(tport, role="spoke") as tr, Ros2Rgbd(ada) as adapter, VisionObjects(vis):
        seen = Watcher(tr, "r7/objects/vision", "r7/status/vision")
        pubs = {key: tr.publisher(key) for key in (
            "camera/camera/color/image_raw", "camera/camera/aligned_depth_to_color/image_raw",
            "camera/camera/color/camera_info", "tf", "tf_static")}
        wait_for(lambda: all(p.matching_status.matching for p in pubs.values()), 5, "matching")
        pubs["camera/camera/color/camera_info"].put(ros2_info(525.0, 525.0, 319.5, 239.5, 640, 480))
        pubs["tf_static"].put(tf_message(STATIC, 0.0))
        for i in range(3):  # the head turning to the left, 90 degrees, as the image is taken
            pubs["tf"].put(pan(math.pi / 2, 29.9 + 0.1 * i))
        wait_for(lambda: adapter.status().counters.get("transforms") == 3
                 and adapter.status().counters.get("camera_infos") == 1, 5, "the transforms")
        pubs["camera/camera/color/image_raw"].put(ros2_image(rgb, "rgb8", 30.0))
        pubs["camera/camera/aligned_depth_to_color/image_raw"].put(ros2_image(depth, "16UC1", 30.0))
        wait_for(lambda: seen.received, 20, "objects from the turned camera's frame")
        chairs = [o for o in seen.received[0].objects if o.type == "chair"]
        assert len(chairs) == 2
        # looking left: the chairs 1.8-2.2 m ahead of the lens are 1.8-2.2 m to the robot's left (+y),
        # the left one in the image (camera y > 0) now behind the head's axis (x < 0)
        for c in chairs:
            assert 1.6 < c.pose[1] < 2.5 and abs(c.pose[0]) < 0.8, c.pose
        assert min(c.pose[0] for c in chairs) < -0.3 < 0.3 < max(c.pose[0] for c in chairs)
        assert adapter.status().rejected == {}


def test_the_adapter_publishes_frames_that_waited_in_their_order(runtime_port: int) -> None:
    tport = TransportConfig(port=runtime_port)
    ada = load(ROOT / "etc" / "ros2_rgbd.toml", Ros2RgbdConfig)
    ada = msgspec.structs.replace(
        ada, component=msgspec.structs.replace(ada.component, robot="rv", heartbeat_period=0.2),
        transport=tport, output=msgspec.structs.replace(ada.output, max_rate=0.0),
        mount=msgspec.structs.replace(ada.mount, tf_key="tf"))
    got: list[m.RGBDFrame] = []
    with Transport(tport, role="spoke") as tr:
        tr.subscriber("rv/sensors/rgbd/front",
                      lambda s: got.append(m.decode(s.payload.to_bytes(), m.RGBDFrame)))
        with Ros2Rgbd(ada) as adapter:
            pubs = {k: tr.publisher(k) for k in (
                "camera/camera/color/image_raw", "camera/camera/aligned_depth_to_color/image_raw",
                "camera/camera/color/camera_info", "tf", "tf_static")}
            wait_for(lambda: all(p.matching_status.matching for p in pubs.values()), 5, "matching")

            def sent(key: str, payload: bytes, counter: str, n: int) -> None:
                pubs[key].put(payload)
                wait_for(lambda: adapter.status().counters.get(counter, 0) >= n, 5, counter)

            def pair(t: float, n: int) -> None:
                pubs["camera/camera/color/image_raw"].put(ros2_image(COLOR, "rgb8", t))
                sent("camera/camera/aligned_depth_to_color/image_raw", ros2_image(DEPTH, "16UC1", t),
                     "depth_images", n)

            sent("camera/camera/color/camera_info", ros2_info(10.0, 10.0, 3.5, 2.5, 8, 6), "camera_infos", 1)
            sent("tf_static", tf_message(STATIC, 0.0), "static_transforms", 1)
            sent("tf", pan(0.0, 10.0), "transforms", 1)
            pair(10.05, 1)                                 # waits for the head's pose of its instant
            sent("tf", pan(0.2, 10.1), "transforms", 2)    # which comes: placed, interpolated
            pair(10.15, 2)                                 # waits ...
            pair(10.18, 3)                                 # ... and goes with the newest when this comes
            sent("tf", pan(0.4, 10.2), "transforms", 3)    # 10.18 placed
            pair(10.25, 4)                                 # waits until the adapter stops
            wait_for(lambda: len(got) == 3, 5, "the frames that were placed")
        wait_for(lambda: len(got) == 4, 5, "the last frame, placed when the adapter stopped")
    assert [round(f.header.stamp, 2) for f in got] == [10.05, 10.15, 10.18, 10.25]
    assert [f.header.seq for f in got] == [1, 2, 3, 4]
    assert [round(f.mount.yaw, 3) for f in got] == [0.1, 0.2, 0.36, 0.4]


def test_a_camera_adapter_that_starts_late_still_gets_the_robots_static_transforms(
        tmp_path: Path, runtime_port: int) -> None:
    # /tf_static is sent once, when the robot starts (transient local): the bridge keeps it for later
    # subscribers, and so does `mmr replay --bridge`; an adapter started or restarted later needs it
    import subprocess
    import sys

    from rosbags.rosbag2 import Writer

    from mmr.bags import latched_topics

    bag = tmp_path / "head"
    with Writer(bag, version=9) as writer:
        static = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=typestore())
        moving = writer.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=typestore())
        writer.write(static, 10_000_000_000, tf_message(STATIC, 0.0))
        for i in range(40):
            writer.write(moving, 10_000_000_000 + i * 100_000_000, pan(0.01 * i, 10.0 + 0.1 * i))
    assert latched_topics(bag) == {"/tf_static": 1}
    tport = TransportConfig(port=runtime_port)
    ada = load(ROOT / "etc" / "ros2_rgbd.toml", Ros2RgbdConfig)
    ada = msgspec.structs.replace(
        ada, component=msgspec.structs.replace(ada.component, robot="r8", heartbeat_period=0.2),
        transport=tport, mount=msgspec.structs.replace(ada.mount, tf_key="tf"))
    with Transport(tport, role="hub"):
        replay = subprocess.Popen([sys.executable, "-m", "mmr", "replay", str(bag), "--bridge", "--port",
                                   str(runtime_port), "--wait", "0.5"], cwd=ROOT, stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True)
        try:
            with Transport(tport, role="spoke") as tr:  # until the replay is under way
                heard: list[bytes] = []
                tr.subscriber("tf", lambda sample: heard.append(sample.payload.to_bytes()))
                wait_for(lambda: len(heard) >= 3, 10, "the replay's /tf")
            for _ in range(2):  # started once the static transforms were long sent, then again
                with Ros2Rgbd(ada) as adapter:
                    wait_for(lambda: adapter.status().counters.get("static_transforms") == 1, 5,
                             "the static transforms, from the replay's cache")
        finally:
            out, _ = replay.communicate(timeout=30)
    assert replay.returncode == 0, out

