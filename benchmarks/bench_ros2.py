"""Benchmark of the ROS 2 RGB-D camera adapter (components/ros2_rgbd): what one colour + depth pair costs
from the bridge's CDR payloads to the encoded RGBDFrame the vision component receives.

Baseline, measured in the same run on the same images: the mmr path a native driver takes, encoding the
same RGBDFrame and decoding it as the vision component does, which the system pays with or without the
adapter. For scale, the SSD detector's time on one 640x480 frame (what the frame is for) is printed too.

    .venv/bin/python -m benchmarks ros2
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from components.ros2_rgbd.component import CameraAdapter, Ros2RgbdConfig
from mmr import messages
from mmr.config import load
from mmr.messages import Array, CameraIntrinsics, Header, RGBDFrame
from mmr.ros2 import compressed_depth_data, encode_cdr, ros_header, typestore

ROOT = Path(__file__).resolve().parents[1]
SIZES = ((640, 480), (1280, 720))


def _cdr_image(pixels: np.ndarray, encoding: str, t: float) -> bytes:
    T = typestore().types
    header = ros_header(t, "camera_color_optical_frame")
    rows = np.ascontiguousarray(pixels).reshape(pixels.shape[0], -1).view(np.uint8)
    msg = T["sensor_msgs/msg/Image"](header=header, height=pixels.shape[0], width=pixels.shape[1],
                                     encoding=encoding, is_bigendian=0, step=rows.shape[1],
                                     data=rows.reshape(-1))
    return encode_cdr(msg, "sensor_msgs/msg/Image")


def _cdr_compressed_depth(depth: np.ndarray, t: float) -> bytes:
    """16UC1 as image_transport's compressedDepth publisher sends it, as CDR."""
    T = typestore().types
    data = np.frombuffer(compressed_depth_data(depth, "16UC1"), np.uint8)
    msg = T["sensor_msgs/msg/CompressedImage"](header=ros_header(t, "camera_color_optical_frame"),
                                               format="16UC1; compressedDepth png", data=data)
    return encode_cdr(msg, "sensor_msgs/msg/CompressedImage")


def _room_depth(width: int, height: int, rng: np.random.Generator) -> np.ndarray:
    """A depth image that compresses as a room does (a floor, a wall, boxes, noise), in millimetres."""
    rows = np.linspace(1.0, 0.0, height)[:, None]
    depth = np.broadcast_to(1500 + 3000 * rows, (height, width)).copy()
    for _ in range(6):
        x, y = rng.integers(0, width - 80), rng.integers(0, height - 80)
        depth[y:y + 80, x:x + 80] = rng.integers(800, 3000)
    depth += rng.normal(0.0, 4.0, depth.shape)
    return depth.clip(0, 65535).astype(np.uint16)


def _ms_per_call(fn: Callable[[int], object], n: int) -> float:
    fn(0)  # warm-up
    t0 = time.perf_counter()
    for i in range(n):
        fn(i)
    return (time.perf_counter() - t0) / n * 1e3


def _pair_costs(base: Ros2RgbdConfig, width: int, height: int, rng: np.random.Generator,
                depth_format: str = "raw") -> tuple[float, float]:
    """ms per pair through the adapter (to the vision's decoded frame) and for the native baseline."""
    cfg = msgspec.structs.replace(base, input=msgspec.structs.replace(
        base.input, info_key="", intrinsics=[525.0, 525.0, width / 2, height / 2], depth_format=depth_format),
        output=msgspec.structs.replace(base.output, max_rate=0.0))
    bgr = rng.integers(0, 255, (height, width, 3), dtype=np.uint8)
    n = 40
    colors = [_cdr_image(bgr, "bgr8", 1.0 + i / 30) for i in range(n)]
    if depth_format == "compressedDepth":
        depth = _room_depth(width, height, rng)
        depths = [_cdr_compressed_depth(depth, 1.0 + i / 30 + 0.002) for i in range(n)]
    else:
        depth = rng.integers(300, 6000, (height, width), dtype=np.uint16)
        depths = [_cdr_image(depth, "16UC1", 1.0 + i / 30 + 0.002) for i in range(n)]
    frame = RGBDFrame(header=Header(stamp=1.0, frame_id="camera"),
                      intrinsics=CameraIntrinsics(fx=525.0, fy=525.0, cx=width / 2, cy=height / 2),
                      depth=Array.from_numpy(depth), color=Array.from_numpy(bgr[:, :, ::-1]))

    def native(_i: int) -> None:
        got = messages.decode(messages.encode(frame), RGBDFrame)
        got.color.to_numpy(), got.depth.to_numpy()

    adapter_ms, native_ms = [], []
    for _ in range(3):  # alternated, so that load on the machine hits both alike
        adapter = CameraAdapter(cfg)  # fresh stamps for the pairing

        def through_adapter(i: int, adapter: CameraAdapter = adapter) -> None:
            adapter.on_color(colors[i % n])
            made = adapter.on_depth(depths[i % n])
            assert made is not None
            got = messages.decode(messages.encode(made), RGBDFrame)
            got.color.to_numpy(), got.depth.to_numpy()

        adapter_ms.append(_ms_per_call(through_adapter, n - 1))
        native_ms.append(_ms_per_call(native, n))
    return min(adapter_ms), min(native_ms)


def _tf_message(transforms: list[tuple[str, str, tuple[float, float, float], float]], t: float) -> Any:
    """A deserialised TFMessage of (parent, child, translation, yaw) transforms at stamp t."""
    import math

    T = typestore().types
    return T["tf2_msgs/msg/TFMessage"](transforms=[T["geometry_msgs/msg/TransformStamped"](
        header=ros_header(t, parent), child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z),
            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                       w=math.cos(yaw / 2))))
        for parent, child, (x, y, z), yaw in transforms])


def _mount_lookup_us() -> tuple[float, float]:
    """Microseconds to look up a head camera's pose at a recent stamp: in a TransformBuffer holding 10 s
    of a pan and a tilt joint at 100 Hz (interpolated), and, the baseline, in the same tree of fixed
    transforms (what `mmr ros2 mounts` composes once)."""
    from mmr.tf import TransformBuffer, tree_of

    fixed = [("base_link", "torso", (0.0, 0.0, 0.8), 0.0),
             ("head_tilt", "camera_link", (0.05, 0.0, 0.1), 0.0),
             ("camera_link", "camera_color_optical_frame", (0.0, 0.0, 0.0), 0.0)]
    joints = [("torso", "head_pan", (0.0, 0.0, 0.3), 0.0), ("head_pan", "head_tilt", (0.0, 0.0, 0.05), 0.0)]
    buffer = TransformBuffer(horizon=10.0)
    buffer.add_message(_tf_message(fixed, 0.0), static=True)
    for i in range(1000):
        buffer.add_message(_tf_message([(p, c, xyz, 0.001 * i) for p, c, xyz, _ in joints], 100.0 + i / 100),
                           static=False)
    tree = tree_of([_tf_message(fixed + joints, 0.0)])
    n = 2000

    def moving(i: int) -> None:
        buffer.between("base_link", "camera_color_optical_frame", 109.9 - (i % 10) / 100)

    def still(_i: int) -> None:
        tree.between("base_link", "camera_color_optical_frame")

    best_moving = min(_ms_per_call(moving, n) for _ in range(3))
    best_still = min(_ms_per_call(still, n) for _ in range(3))
    return best_moving * 1e3, best_still * 1e3


def main() -> None:
    base = load(ROOT / "etc" / "ros2_rgbd.toml", Ros2RgbdConfig)
    rng = np.random.default_rng(0)
    for width, height in SIZES:
        a, b = _pair_costs(base, width, height, rng)
        print(f"{width}x{height} bgr8 + 16UC1 pair:")
        print(f"  ROS 2 CDR -> adapter -> RGBDFrame -> vision  {a:7.2f} ms   ({1e3 / a:6.0f} pairs/s)")
        print(f"  native RGBDFrame encode + decode             {b:7.2f} ms   (baseline)")
        print(f"  ratio                                        {a / b:7.2f} x")
    a, b = _pair_costs(base, 640, 480, rng, depth_format="compressedDepth")
    print("640x480 bgr8 + compressedDepth (16UC1 PNG of a room) pair:")
    print(f"  ROS 2 CDR -> adapter -> RGBDFrame -> vision  {a:7.2f} ms   ({1e3 / a:6.0f} pairs/s)")
    print(f"  native RGBDFrame encode + decode             {b:7.2f} ms   (baseline)")
    print(f"  ratio                                        {a / b:7.2f} x")

    moving, still = _mount_lookup_us()
    print("a head camera's pose at a frame's stamp ([mount] tf_key), 2 joints at 100 Hz, 10 s kept:")
    print(f"  TransformBuffer, interpolated                {moving:7.1f} us")
    print(f"  the same tree, fixed transforms              {still:7.1f} us   (baseline)")
    print(f"  ratio                                        {moving / still:7.2f} x")

    model = ROOT / "models" / "ssd_mobilenetv2_oidv4.onnx"
    if not model.is_file():
        print("detector: skipped (no model; make setup)")
        return
    from components.vision.pipeline import ObjectPipeline
    from components.vision.settings import VisionConfig

    pipeline = ObjectPipeline(load(ROOT / "etc" / "vision.toml", VisionConfig), with_detector=True)
    image = rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)
    depth = np.full((480, 640), 2000, np.uint16)
    k = (525.0, 525.0, 320.0, 240.0)
    detect = _ms_per_call(lambda _i: pipeline.detect_and_locate(image, depth, 1000.0, k), 5)
    print(f"for scale: the SSD detector on one 640x480 frame  {detect:7.1f} ms")


if __name__ == "__main__":
    main()
