"""The ROS 2 RGB-D camera adapter: sensor_msgs/msg/Image and CameraInfo in CDR (as zenoh-bridge-ros2dds
publishes a camera driver's topics) decoded for every supported encoding and layout, paired by stamp,
rate-limited, bad input named and counted; over real Zenoh, a real Kinect frame sent as a ROS 2 camera's
topics is detected by the vision component."""

from __future__ import annotations

import dataclasses
import io
import math
import struct
from pathlib import Path

import msgspec
import numpy as np
import pytest
from support import Watcher, wait_for

from components.ros2_rgbd.component import CameraAdapter, Ros2Rgbd, Ros2RgbdConfig
from mmr.component import Rejected
from mmr.config import ConfigError, load
from mmr.messages import MessageError
from mmr.ros2 import (
    COLOR_ENCODINGS,
    DEPTH_ENCODINGS,
    UnsupportedEncoding,
    camera_intrinsics,
    compressed_depth_data,
    compressed_depth_pixels,
    decode_cdr,
    encode_cdr,
    image_pixels,
    ros_header,
    typestore,
)
from mmr.transport import Transport, TransportConfig

ROOT = Path(__file__).resolve().parents[1]
TUM = ROOT.parent / "shared" / "data" / "rgbd" / "tum_rgbd_desk_chairs"
MODEL = ROOT / "models" / "ssd_mobilenetv2_oidv4.onnx"
T = typestore().types


def header(t: float, frame: str = "camera_color_optical_frame"):
    return ros_header(t, frame)


def ros2_image(pixels: np.ndarray, encoding: str, t: float, *, pad: int = 0, bigendian: bool = False,
               frame: str = "camera_color_optical_frame") -> bytes:
    """`pixels` as a CDR sensor_msgs/msg/Image; `pad` bytes at each row's end, as some drivers align rows."""
    a = np.ascontiguousarray(pixels)
    if bigendian:
        a = a.astype(a.dtype.newbyteorder(">"))
    rows = a.reshape(a.shape[0], -1).view(np.uint8)
    data = np.hstack([rows, np.full((rows.shape[0], pad), 0xAB, np.uint8)])
    msg = T["sensor_msgs/msg/Image"](header=header(t, frame), height=a.shape[0], width=a.shape[1],
                                     encoding=encoding, is_bigendian=int(bigendian), step=data.shape[1],
                                     data=data.reshape(-1))
    return encode_cdr(msg, "sensor_msgs/msg/Image")


def ros2_compressed(rgb: np.ndarray, t: float, fmt: str = "jpeg") -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    # quality 95: compressed_image_transport's default jpeg_quality
    Image.fromarray(rgb).save(buf, format="JPEG" if fmt == "jpeg" else "PNG", quality=95)
    msg = T["sensor_msgs/msg/CompressedImage"](header=header(t), format=fmt,
                                               data=np.frombuffer(buf.getvalue(), np.uint8))
    return encode_cdr(msg, "sensor_msgs/msg/CompressedImage")


def ros2_compressed_depth(depth: np.ndarray, encoding: str, t: float, *, compression: str = "png") -> bytes:
    """`depth` as image_transport's compressedDepth publisher sends it, as CDR."""
    msg = T["sensor_msgs/msg/CompressedImage"](
        header=header(t), format=f"{encoding}; compressedDepth {compression}",
        data=np.frombuffer(compressed_depth_data(depth, encoding), np.uint8))
    return encode_cdr(msg, "sensor_msgs/msg/CompressedImage")


def ros2_info(fx: float, fy: float, cx: float, cy: float, width: int, height: int, t: float = 0.0) -> bytes:
    k = np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1], dtype=float)
    roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    msg = T["sensor_msgs/msg/CameraInfo"](
        header=header(t), height=height, width=width, distortion_model="plumb_bob", d=np.zeros(5), k=k,
        r=np.eye(3).reshape(-1), p=np.zeros(12), binning_x=0, binning_y=0, roi=roi)
    return encode_cdr(msg, "sensor_msgs/msg/CameraInfo")


def decoded(payload: bytes) -> object:
    return decode_cdr(payload, "sensor_msgs/msg/Image")


# --- decoding ---------------------------------------------------------------------------------------------

RGB = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)


@pytest.mark.parametrize("encoding", COLOR_ENCODINGS)
def test_every_colour_encoding_reads_as_rgb(encoding: str) -> None:
    source = {"rgb8": RGB, "bgr8": RGB[:, :, ::-1], "rgba8": np.dstack([RGB, np.full((4, 5), 7, np.uint8)]),
              "bgra8": np.dstack([RGB[:, :, ::-1], np.full((4, 5), 7, np.uint8)]), "mono8": RGB[:, :, 0]}
    got = image_pixels(decoded(ros2_image(source[encoding], encoding, 1.0, pad=3)), COLOR_ENCODINGS)
    want = np.repeat(RGB[:, :, :1], 3, axis=2) if encoding == "mono8" else RGB
    assert got.dtype == np.uint8 and got.shape == (4, 5, 3)
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("bigendian", [False, True])
def test_depth_reads_in_its_units_whatever_the_byte_order_and_stride(bigendian: bool) -> None:
    mm = np.array([[0, 1000, 65535], [1234, 2, 300]], dtype=np.uint16)
    got = image_pixels(decoded(ros2_image(mm, "16UC1", 1.0, pad=2, bigendian=bigendian)), DEPTH_ENCODINGS)
    assert got.dtype == np.uint16 and got.dtype.isnative
    np.testing.assert_array_equal(got, mm)
    metres = np.array([[np.nan, 1.5], [0.25, np.inf]], dtype=np.float32)
    got = image_pixels(decoded(ros2_image(metres, "32FC1", 1.0, bigendian=bigendian)), DEPTH_ENCODINGS)
    np.testing.assert_array_equal(got, metres)  # NaN (no return) stays NaN: the vision drops it


def test_images_that_cannot_be_read_are_named() -> None:
    with pytest.raises(UnsupportedEncoding, match="'bayer_rggb8' is not one of"):
        image_pixels(decoded(ros2_image(RGB[:, :, 0], "bayer_rggb8", 1.0)), COLOR_ENCODINGS)
    with pytest.raises(UnsupportedEncoding, match="'rgb8'"):  # a colour topic configured as the depth
        image_pixels(decoded(ros2_image(RGB, "rgb8", 1.0)), DEPTH_ENCODINGS)
    msg = decoded(ros2_image(RGB, "rgb8", 1.0))
    with pytest.raises(MessageError, match="truncated"):
        image_pixels(dataclasses.replace(msg, data=msg.data[:-1]), COLOR_ENCODINGS)
    with pytest.raises(MessageError, match="step 14 bytes is shorter"):
        image_pixels(dataclasses.replace(msg, step=14), COLOR_ENCODINGS)
    with pytest.raises(MessageError, match="empty"):
        image_pixels(dataclasses.replace(msg, height=0), COLOR_ENCODINGS)


def test_camera_info_gives_the_pinhole_and_refuses_an_uncalibrated_camera() -> None:
    info = decode_cdr(ros2_info(615.0, 616.0, 320.5, 240.5, 640, 480), "sensor_msgs/msg/CameraInfo")
    assert camera_intrinsics(info) == (615.0, 616.0, 320.5, 240.5, 640, 480)
    zeros = decode_cdr(ros2_info(0.0, 0.0, 0.0, 0.0, 640, 480), "sensor_msgs/msg/CameraInfo")
    with pytest.raises(MessageError, match="uncalibrated"):
        camera_intrinsics(zeros)
    nan = decode_cdr(ros2_info(615.0, 615.0, math.nan, 240.0, 640, 480), "sensor_msgs/msg/CameraInfo")
    with pytest.raises(MessageError, match="principal point"):
        camera_intrinsics(nan)


# --- pairing, throttling, rejections ----------------------------------------------------------------------


def config(**inp: object) -> Ros2RgbdConfig:
    cfg = load(ROOT / "etc" / "ros2_rgbd.toml", Ros2RgbdConfig)
    out = inp.pop("output", {})
    return msgspec.structs.replace(cfg, input=msgspec.structs.replace(cfg.input, **inp),
                                   output=msgspec.structs.replace(cfg.output, **out))


COLOR = np.zeros((6, 8, 3), np.uint8)
DEPTH = np.full((6, 8), 1500, np.uint16)


def test_colour_and_depth_pair_by_stamp_into_frames_at_the_configured_rate() -> None:
    cam = CameraAdapter(config(output={"max_rate": 5.0}))
    cam.on_info(ros2_info(10.0, 10.0, 3.5, 2.5, 8, 6))
    assert cam.on_color(ros2_image(COLOR, "rgb8", 1.000)) is None  # waits for its depth
    frame = cam.on_depth(ros2_image(DEPTH, "16UC1", 1.012))        # 12 ms later: within max_skew
    assert frame is not None and frame.header.stamp == pytest.approx(1.0) and frame.header.seq == 1
    assert frame.header.frame_id == "camera_color_optical_frame" and frame.depth_scale == 1000.0
    assert (frame.intrinsics.fx, frame.intrinsics.cx) == (10.0, 3.5)
    np.testing.assert_array_equal(frame.depth.to_numpy(), DEPTH)
    assert frame.color.to_numpy().shape == (6, 8, 3)
    # 0.1 s after the last frame is within 1 / 5 Hz: both images are skipped before any conversion
    assert cam.on_depth(ros2_image(DEPTH, "16UC1", 1.100)) is None
    assert cam.on_color(ros2_image(COLOR, "rgb8", 1.105)) is None and cam.counts["throttled"] == 2
    assert cam.on_color(ros2_image(COLOR[:1], "rgb8", 1.150)) is None  # not converted: not rejected either
    # a colour image whose depth never comes is dropped when a later pair is made
    assert cam.on_color(ros2_image(COLOR, "bgr8", 1.300)) is None
    assert cam.on_color(ros2_image(COLOR, "rgb8", 1.400)) is None
    later = cam.on_depth(ros2_image(DEPTH, "16UC1", 1.401))
    assert later is not None and later.header.stamp == pytest.approx(1.4)
    assert cam.counts["unpaired_color"] == 1 and cam.counts["frames"] == 2 and cam.counts["throttled"] == 3
    # a bag played again: stamps go back, and the rate starts anew
    cam.on_color(ros2_image(COLOR, "rgb8", 1.000))
    assert cam.on_depth(ros2_image(DEPTH, "16UC1", 1.001)) is not None
    # more than `pending` lonely images: the oldest go, counted
    for i in range(6):
        cam.on_depth(ros2_image(DEPTH, "16UC1", 2.0 + 0.2 * i))
    assert cam.counts["unpaired_depth"] == 2


def test_bad_camera_input_is_rejected_by_reason_and_later_frames_still_pair() -> None:
    cam = CameraAdapter(config(frame_id="camera_color_optical_frame", output={"max_rate": 0.0}))

    def reason(fn, payload: bytes) -> str:
        with pytest.raises(Rejected) as err:
            fn(payload)
        return err.value.reason

    cam.on_color(ros2_image(COLOR, "rgb8", 1.0))
    assert reason(cam.on_depth, ros2_image(DEPTH, "16UC1", 1.0)) == "no_camera_info"
    assert reason(cam.on_info, ros2_info(0, 0, 0, 0, 8, 6)) == "bad_camera_info"
    cam.on_color(ros2_image(COLOR, "rgb8", 1.5))
    with pytest.raises(Rejected, match="the last was refused: CameraInfo focal lengths"):
        cam.on_depth(ros2_image(DEPTH, "16UC1", 1.5))
    assert reason(cam.on_info, b"\x00\x01\x00\x00 not a camera info") == "malformed_ros2"
    cam.on_info(ros2_info(10.0, 10.0, 3.5, 2.5, 8, 6))
    assert reason(cam.on_color, b"\x00\x01\x00\x00\x05") == "malformed_ros2"
    assert reason(cam.on_color, ros2_image(COLOR[:, :, 0], "bayer_rggb8", 2.0)) == "unsupported_encoding"
    assert reason(cam.on_depth, ros2_image(COLOR, "rgb8", 2.0)) == "unsupported_encoding"
    assert reason(cam.on_color, ros2_image(COLOR, "rgb8", 2.0, frame="map")) == "wrong_frame"
    assert reason(cam.on_color, ros2_image(COLOR, "rgb8", 0.0)) == "bad_stamp"  # a driver that never stamps
    cam.on_color(ros2_image(COLOR, "rgb8", 3.0))
    assert reason(cam.on_depth, ros2_image(DEPTH[:3], "16UC1", 3.0)) == "size_mismatch"  # not registered
    cam.on_color(ros2_image(COLOR, "rgb8", 4.0))
    frame = cam.on_depth(ros2_image(DEPTH.astype(np.float32) / 1000, "32FC1", 4.0))
    assert frame is not None and frame.depth.to_numpy().dtype == np.float32
    cam.on_info(ros2_info(10.0, 10.0, 3.5, 2.5, 640, 480))  # camera info of another resolution
    cam.on_color(ros2_image(COLOR, "rgb8", 5.0))
    assert reason(cam.on_depth, ros2_image(DEPTH, "16UC1", 5.0)) == "size_mismatch"


def test_compressed_colour_and_fixed_intrinsics() -> None:
    cam = CameraAdapter(config(color_format="compressed", info_key="", intrinsics=[10.0, 10.0, 3.5, 2.5]))
    rgb = np.zeros((6, 8, 3), np.uint8)
    rgb[:, :4] = (200, 30, 10)
    cam.on_color(ros2_compressed(rgb, 1.0, "png"))
    frame = cam.on_depth(ros2_image(DEPTH, "16UC1", 1.0))
    assert frame is not None and frame.intrinsics.fy == 10.0
    np.testing.assert_array_equal(frame.color.to_numpy(), rgb)  # PNG is lossless
    bad = T["sensor_msgs/msg/CompressedImage"](header=header(2.0), format="jpeg",
                                               data=np.frombuffer(b"not a jpeg", np.uint8))
    with pytest.raises(Rejected, match="does not decode") as err:
        cam.on_color(encode_cdr(bad, "sensor_msgs/msg/CompressedImage"))
    assert err.value.reason == "bad_image"


def compressed(payload: bytes) -> object:
    return decode_cdr(payload, "sensor_msgs/msg/CompressedImage")


@pytest.mark.parametrize("encoding", ["16UC1", "mono16"])
def test_compressed_depth_of_integer_depth_is_the_raw_depth(encoding: str) -> None:
    mm = np.array([[0, 1000, 65535], [1234, 2, 300]], dtype=np.uint16)
    got = compressed_depth_pixels(compressed(ros2_compressed_depth(mm, encoding, 1.0)))
    assert got.dtype == np.uint16 and got.shape == (2, 3)
    np.testing.assert_array_equal(got, mm)  # PNG is lossless


def test_compressed_depth_of_float_depth_is_metres_within_its_quantisation() -> None:
    metres = np.array([[0.3, 1.0, 2.5, 4.0], [7.9, np.nan, 12.0, np.inf]], dtype=np.float32)
    got = compressed_depth_pixels(compressed(ros2_compressed_depth(metres, "32FC1", 1.0)))
    assert got.dtype == np.float32 and got.shape == metres.shape
    near = metres[0]
    step = near**2 / (100.0 * 101.0)  # one step of the inverse depth at that range
    assert np.all(np.abs(got[0] - near) <= step * 1.01), (got[0], near)
    assert abs(got[1, 0] - 7.9) <= 7.9**2 / 10100
    assert np.isnan(got[1, 1:]).all()  # no return, and beyond the publisher's depth_max, stay no return


def test_compressed_depth_that_cannot_be_read_is_named() -> None:
    mm = np.full((2, 3), 1000, np.uint16)
    with pytest.raises(UnsupportedEncoding, match="only PNG is read"):
        compressed_depth_pixels(compressed(ros2_compressed_depth(mm, "16UC1", 1.0, compression="rvl")))
    with pytest.raises(UnsupportedEncoding, match="'rgb8'"):
        compressed_depth_pixels(compressed(ros2_compressed_depth(mm, "rgb8", 1.0)))
    msg = compressed(ros2_compressed_depth(mm, "16UC1", 1.0))
    with pytest.raises(MessageError, match="truncated"):
        compressed_depth_pixels(dataclasses.replace(msg, data=msg.data[:12]))
    with pytest.raises(MessageError, match="does not decode"):
        compressed_depth_pixels(dataclasses.replace(msg, data=msg.data[:40]))
    old_style = dataclasses.replace(msg, format="16UC1; compressedDepth")  # ROS 1's format string: PNG
    np.testing.assert_array_equal(compressed_depth_pixels(old_style), mm)
    colour = ros2_compressed(RGB, 1.0, "png")  # a colour PNG behind the header: not depth
    data = struct.pack("<i2f", 0, 0.0, 0.0) + bytes(compressed(colour).data)
    with pytest.raises(MessageError, match="not 16-bit single-channel depth"):
        compressed_depth_pixels(dataclasses.replace(msg, data=np.frombuffer(data, np.uint8)))
    float_msg = compressed(ros2_compressed_depth(mm.astype(np.float32), "32FC1", 1.0))
    bad = struct.pack("<i2f", 0, float("nan"), 0.0) + bytes(float_msg.data)[12:]
    with pytest.raises(MessageError, match="quantisation"):
        compressed_depth_pixels(dataclasses.replace(float_msg, data=np.frombuffer(bad, np.uint8)))


def test_the_adapter_pairs_compressed_depth_and_counts_what_it_cannot_read() -> None:
    cam = CameraAdapter(config(depth_format="compressedDepth", output={"max_rate": 0.0}))
    cam.on_info(ros2_info(10.0, 10.0, 3.5, 2.5, 8, 6))
    cam.on_color(ros2_image(COLOR, "rgb8", 1.0))
    frame = cam.on_depth(ros2_compressed_depth(DEPTH, "16UC1", 1.0))
    assert frame is not None
    np.testing.assert_array_equal(frame.depth.to_numpy(), DEPTH)
    cam.on_color(ros2_image(COLOR, "rgb8", 2.0))
    frame = cam.on_depth(ros2_compressed_depth(DEPTH / 1000.0, "32FC1", 2.0))
    assert frame is not None and frame.depth.to_numpy().dtype == np.float32
    np.testing.assert_allclose(frame.depth.to_numpy(), 1.5, atol=1.5**2 / 10100)
    with pytest.raises(Rejected) as err:
        cam.on_depth(ros2_compressed_depth(DEPTH, "16UC1", 3.0, compression="rvl"))
    assert err.value.reason == "unsupported_encoding"
    with pytest.raises(Rejected) as err:  # a raw Image on a topic configured as compressedDepth
        cam.on_depth(ros2_image(DEPTH, "16UC1", 3.0))
    assert err.value.reason == "malformed_ros2" and "CompressedImage" in str(err.value)


def test_configs_that_cannot_work_are_refused_at_load(tmp_path: Path) -> None:
    text = (ROOT / "etc" / "ros2_rgbd.toml").read_text()
    for old, new, says in (
        ('info_key = "camera/camera/color/camera_info"', 'info_key = ""',
         "intrinsics = \\[fx, fy, cx, cy\\]"),
        ('color_key = "camera/camera/color/image_raw"', 'color_key = "/camera/color/image_raw"',
         "the ROS topic"),
        ('max_skew = 0.02', 'max_skew = -1', "max_skew"),
        ('camera = "front"', 'camera = "front/left"', "key segment"),
        ('depth_scale = 1000.0', 'depth_scal = 1000.0', "depth_scal"),
        ('max_rate = 10.0', 'max_rate = 60.0', "max_skew = 0.02 s is not below 1 / output.max_rate"),
        ('color_key = "camera/camera/color/image_raw"',
         'color_key = "camera/camera/color/image_raw/compressed"',
         "an image_transport compressed topic: set input.color_format = 'compressed'"),
    ):
        assert old in text, old
        path = tmp_path / "bad.toml"
        path.write_text(text.replace(old, new))
        with pytest.raises(ConfigError, match=says):
            load(path, Ros2RgbdConfig)


# --- over Zenoh, into the vision component -----------------------------------------------------------------


def frames_vision(robot: str, transport: TransportConfig):
    """etc/vision.toml detecting on RGB-D frames (the adapter's), on a robot without odometry."""
    from components.vision.settings import VisionConfig

    vis = load(ROOT / "etc" / "vision.toml", VisionConfig)
    return msgspec.structs.replace(
        vis, component=msgspec.structs.replace(vis.component, robot=robot, heartbeat_period=0.2),
        camera=msgspec.structs.replace(vis.camera, frames=True, detections=False),
        output=msgspec.structs.replace(vis.output, require_odometry=False), transport=transport)


@pytest.mark.skipif(not (TUM.is_dir() and MODEL.is_file()),
                    reason=f"needs the TUM frame in {TUM} and the detector model (make setup)")
@pytest.mark.parametrize("transport", ["raw", "compressed"])
def test_a_ros2_cameras_topics_reach_the_detector_through_the_adapter(runtime_port: int,
                                                                     transport: str) -> None:
    # "compressed": a bag recorded with image_transport's compressed colour (JPEG) and compressedDepth
    from components.vision import _vision
    from components.vision.objects import VisionObjects

    tport = TransportConfig(port=runtime_port)
    ada = load(ROOT / "etc" / "ros2_rgbd.toml", Ros2RgbdConfig)
    ada = msgspec.structs.replace(
        ada, component=msgspec.structs.replace(ada.component, robot="r6", heartbeat_period=0.2),
        input=msgspec.structs.replace(ada.input, depth_scale=5000.0,  # TUM's depth PNGs: 5000 per metre
                                      color_key="r6_bridge/camera/color/image_raw",
                                      depth_key="r6_bridge/camera/aligned_depth_to_color/image_raw",
                                      info_key="r6_bridge/camera/color/camera_info",
                                      color_format="compressed" if transport == "compressed" else "raw",
                                      depth_format="compressedDepth" if transport == "compressed" else "raw"),
        transport=tport)
    rgb = _vision.read_image(str(TUM / "TUM_color.png"))
    depth = _vision.read_depth(str(TUM / "TUM_depth.png"))
    vis = frames_vision("r6", tport)
    with Transport(tport, role="spoke") as tr, Ros2Rgbd(ada) as adapter, VisionObjects(vis):
        seen = Watcher(tr, "r6/objects/vision", "r6/status/vision")
        color = tr.publisher("r6_bridge/camera/color/image_raw")
        aligned = tr.publisher("r6_bridge/camera/aligned_depth_to_color/image_raw")
        info = tr.publisher("r6_bridge/camera/color/camera_info")
        wait_for(lambda: all(p.matching_status.matching for p in (color, aligned, info)), 5, "matching")
        info.put(ros2_info(525.0, 525.0, 319.5, 239.5, 640, 480))
        wait_for(lambda: adapter.status().counters.get("camera_infos") == 1, 5, "the camera info")
        color.put(b"\x00\x01\x00\x00 truncated")
        if transport == "compressed":
            color.put(ros2_compressed(rgb, 30.0, "jpeg"))
            aligned.put(ros2_compressed_depth(depth, "16UC1", 30.004))
        else:
            color.put(ros2_image(rgb[:, :, ::-1], "bgr8", 30.0))  # a driver's usual BGR
            aligned.put(ros2_image(depth, "16UC1", 30.004))
        wait_for(lambda: seen.received, 20, "objects from the adapter's frame")
        msg = seen.received[0]
        assert sorted(o.type for o in msg.objects) == ["chair", "chair", "table"]  # as from the PNGs
        assert msg.header.stamp == pytest.approx(30.0)
        status = adapter.status()
        assert status.rejected == {"malformed_ros2": 1} and status.counters["frames"] == 1


def test_a_camera_key_that_stays_silent_is_said_and_counted(runtime_port: int,
                                                            caplog: pytest.LogCaptureFixture) -> None:
    # realsense-ros 3.x publishes /camera/color/image_raw: with 4.x's keys the adapter hears nothing
    from rich.console import Console

    from mmr.status_view import StatusBook, render_table

    cfg = config()
    cfg = msgspec.structs.replace(
        cfg, component=msgspec.structs.replace(cfg.component, robot="r9", heartbeat_period=0.1,
                                               silent_after=0.3),
        transport=TransportConfig(port=runtime_port))
    with caplog.at_level("WARNING"), Transport(TransportConfig(port=runtime_port), role="spoke") as tr, \
            Ros2Rgbd(cfg) as adapter:
        wait_for(lambda: adapter.status().counters.get("silent_inputs") == 3, 5, "three silent keys")
        color = tr.publisher("camera/camera/color/image_raw")
        wait_for(lambda: color.matching_status.matching, 5, "the adapter's subscription")
        color.put(ros2_image(COLOR, "rgb8", 1.0))
        wait_for(lambda: adapter.status().counters.get("silent_inputs") == 2, 5, "the colour heard")
        book = StatusBook()
        book.update("r9/status/ros2_rgbd", adapter.status())
        console = Console(width=200, record=True)
        console.print(render_table([book.view("r9/status/ros2_rgbd")]))
        assert "running (2 inputs silent)" in console.export_text()
    said = [r.getMessage() for r in caplog.records if "since the start" in r.getMessage()]
    assert len(said) == 3 and any("camera/camera/aligned_depth_to_color/image_raw" in m for m in said)
