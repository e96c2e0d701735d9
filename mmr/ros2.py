"""ROS 2 messages in CDR, as zenoh-bridge-ros2dds publishes them on Zenoh, without a ROS install (PyPI
`rosbags`' typestore). The adapters that turn them into mmr messages (the LIDAR's LaserScan input, the
odometry adapter, the RGB-D camera adapter) decode through here."""

from __future__ import annotations

import functools
import io
import math
import struct
from typing import Any

import numpy as np

from mmr.messages import MessageError


@functools.lru_cache(maxsize=1)
def typestore() -> Any:
    """The ROS 2 Humble message definitions (the wire format of the common messages since Foxy)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def decode_cdr(payload: bytes | bytearray | memoryview, msgtype: str) -> Any:
    """A CDR payload as a `msgtype` (e.g. "nav_msgs/msg/Odometry") message object.

    Raises:
        MessageError: the payload is not such a message (truncated, foreign, another type).
    """
    try:
        return typestore().deserialize_cdr(bytes(payload), msgtype)
    except Exception as err:  # rosbags raises assorted errors on truncated or foreign payloads
        raise MessageError(f"ROS 2 {msgtype} (CDR): {type(err).__name__}: {err}") from err


def decode_input(payload: bytes | bytearray | memoryview, msgtype: str) -> Any:
    """`decode_cdr` for a component's raw ROS 2 input: a payload that is not such a message is rejected
    (`mmr.component.Rejected`) as `malformed_ros2`, counted by the component and named in its log."""
    from mmr.component import Rejected

    try:
        return decode_cdr(payload, msgtype)
    except MessageError as err:
        raise Rejected("malformed_ros2", str(err)) from err


def encode_cdr(message: Any, msgtype: str) -> bytes:
    """A message object of `typestore().types[msgtype]` as the CDR a ROS 2 publisher sends."""
    return bytes(typestore().serialize_cdr(message, msgtype))


def stamp_seconds(header: Any) -> float:
    """A std_msgs/Header's stamp in seconds (ROS 1 and ROS 2 stamps have the same fields in rosbags)."""
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


# --- images (sensor_msgs/msg/Image, sensor_msgs/msg/CameraInfo) -------------------------------------

# REP 118 / sensor_msgs/image_encodings.hpp names -> (numpy dtype, channels). Colour is returned as RGB.
IMAGE_ENCODINGS: dict[str, tuple[str, int]] = {
    "rgb8": ("uint8", 3), "bgr8": ("uint8", 3), "rgba8": ("uint8", 4), "bgra8": ("uint8", 4),
    "mono8": ("uint8", 1), "mono16": ("uint16", 1), "16UC1": ("uint16", 1), "32FC1": ("float32", 1),
}
COLOR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8")
DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")


class UnsupportedEncoding(MessageError):
    """An image encoding this system does not read (Bayer, YUV, 16-bit colour, ...)."""


def image_pixels(msg: Any, encodings: tuple[str, ...]) -> np.ndarray:
    """A deserialised sensor_msgs/msg/Image's pixels as numpy: colour encodings as (h, w, 3) uint8 RGB,
    depth encodings as (h, w) uint16 (units of the driver's depth scale; REP 118: millimetres) or float32
    (metres). The row stride (`step`, which may pad rows) and `is_bigendian` are honoured. The array may
    be a read-only view of the message's data (an unpadded native-order depth image is not copied).

    Raises:
        UnsupportedEncoding: the encoding is not one of `encodings`.
        MessageError: the sizes, the stride and the data's length disagree.
    """
    encoding = str(msg.encoding)
    if encoding not in encodings:
        raise UnsupportedEncoding(f"image encoding {encoding!r} is not one of {list(encodings)}")
    dtype_name, channels = IMAGE_ENCODINGS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        raise MessageError(f"image of {width} x {height} pixels: empty")
    dtype = np.dtype(dtype_name).newbyteorder(">" if msg.is_bigendian else "<")
    row = width * channels * dtype.itemsize
    if step < row:
        raise MessageError(f"image row step {step} bytes is shorter than {width} {encoding} pixels ({row})")
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if data.size < step * (height - 1) + row:
        raise MessageError(f"image data of {data.size} bytes for {height} rows of step {step} (truncated)")
    rows = np.lib.stride_tricks.as_strided(data, shape=(height, row), strides=(step, 1))
    pixels = np.ascontiguousarray(rows).view(dtype).reshape(height, width, channels)
    pixels = pixels.astype(dtype.newbyteorder("="), copy=False)
    if channels == 1:
        return pixels[:, :, 0] if encoding in DEPTH_ENCODINGS else np.repeat(pixels, 3, axis=2)
    if encoding in ("bgr8", "bgra8"):
        rgb = np.empty((height, width, 3), np.uint8)
        for to, source in enumerate((2, 1, 0)):  # per channel: 4x faster than copying a reversed view
            rgb[:, :, to] = pixels[:, :, source]
        return rgb
    return np.ascontiguousarray(pixels[:, :, :3])


def camera_intrinsics(info: Any) -> tuple[float, float, float, float, int, int]:
    """A deserialised sensor_msgs/msg/CameraInfo's pinhole (fx, fy, cx, cy) from K, with its image size
    (width, height; 0 when the driver leaves it unset).

    Raises:
        MessageError: K is not 9 numbers, or fx, fy are not finite and positive, or cx, cy not finite.
    """
    k = np.asarray(info.k, dtype=float).reshape(-1)
    if k.size != 9:
        raise MessageError(f"CameraInfo K has {k.size} values, expected 9")
    fx, fy, cx, cy = (float(k[0]), float(k[4]), float(k[2]), float(k[5]))
    if not (math.isfinite(fx) and math.isfinite(fy) and fx > 0 and fy > 0):
        raise MessageError(f"CameraInfo focal lengths fx={fx}, fy={fy}: not finite and positive "
                           "(an uncalibrated camera publishes zeros)")
    if not (math.isfinite(cx) and math.isfinite(cy)):
        raise MessageError(f"CameraInfo principal point cx={cx}, cy={cy}: not finite")
    return fx, fy, cx, cy, int(info.width), int(info.height)


def compressed_pixels(msg: Any) -> np.ndarray:
    """A deserialised sensor_msgs/msg/CompressedImage (image_transport's `compressed`: JPEG or PNG) as
    (h, w, 3) uint8 RGB.

    Raises:
        MessageError: the data is not an image Pillow can decode.
    """
    import io

    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(bytes(np.asarray(msg.data, dtype=np.uint8)))) as image:
            return np.asarray(image.convert("RGB"))
    except (UnidentifiedImageError, OSError, ValueError) as err:
        raise MessageError(f"compressed image ({msg.format!r}) does not decode: {err}") from err


COMPRESSED_DEPTH_HEADER = struct.Struct("<i2f")
"""compressed_depth_image_transport's ConfigHeader before the PNG: the compression format (an enum) and the
two inverse-depth quantisation parameters (used for 32FC1 only)."""


def compressed_depth_pixels(msg: Any) -> np.ndarray:
    """A deserialised sensor_msgs/msg/CompressedImage of image_transport's `compressedDepth` transport (a
    depth topic's `.../compressedDepth`, format "16UC1; compressedDepth png" or "32FC1; ...") as the
    depth `image_pixels` gives for the raw image: (h, w) uint16 in the driver's units for 16UC1 / mono16,
    float32 metres with NaN (no return) for 32FC1, which the transport stores as quantised inverse depth.

    Raises:
        UnsupportedEncoding: not a depth encoding, or a compression other than PNG (`rvl`).
        MessageError: the data is shorter than its header, or not a 16-bit single-channel PNG.
    """
    form = str(msg.format)
    encoding, _, compression = (part.strip() for part in form.partition(";"))
    if encoding not in DEPTH_ENCODINGS:
        raise UnsupportedEncoding(f"compressedDepth image of encoding {encoding!r} (format {form!r}) is not "
                                  f"one of {list(DEPTH_ENCODINGS)}")
    if compression not in ("", "compressedDepth", "compressedDepth png"):
        raise UnsupportedEncoding(f"compressedDepth format {form!r}: only PNG is read (for RVL, set the "
                                  "publisher's `format` parameter to png)")
    data = bytes(np.asarray(msg.data, dtype=np.uint8))
    if len(data) <= COMPRESSED_DEPTH_HEADER.size:
        raise MessageError(f"compressedDepth data of {len(data)} bytes: no image after its "
                           f"{COMPRESSED_DEPTH_HEADER.size}-byte header (truncated)")
    _, quant_a, quant_b = COMPRESSED_DEPTH_HEADER.unpack_from(data)
    stored = _png_uint16(data[COMPRESSED_DEPTH_HEADER.size:], form)
    if encoding != "32FC1":
        return stored
    if not (math.isfinite(quant_a) and math.isfinite(quant_b) and quant_a > 0):
        raise MessageError(f"compressedDepth 32FC1 quantisation A={quant_a}, B={quant_b}: not a depth coding")
    inverse = stored.astype(np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        metres = np.float32(quant_a) / (inverse - np.float32(quant_b))
    metres[(stored == 0) | ~(metres > 0)] = np.nan  # 0 codes no return (or beyond the encoder's depth_max)
    return metres


def compressed_depth_data(depth: np.ndarray, encoding: str, *, depth_max: float = 10.0,
                          quantization: float = 100.0) -> bytes:
    """The data of a CompressedImage as image_transport's compressedDepth publisher makes it (its
    defaults `depth_max` and `depth_quantization`): the header, then a 16-bit PNG of the depth as it is
    (16UC1, mono16) or of its quantised inverse (32FC1 metres; 0 = no return or beyond `depth_max`).
    What `compressed_depth_pixels` reads: for bags written by tools and tests."""
    from PIL import Image

    quant_a = quant_b = 0.0
    stored = depth
    if encoding == "32FC1":
        quant_a = quantization * (quantization + 1.0)
        quant_b = 1.0 - quant_a / depth_max
        with np.errstate(invalid="ignore", divide="ignore"):
            inverse = quant_a / depth + quant_b
        stored = np.where((depth > 0) & (depth < depth_max), inverse, 0)  # NaN, 0 and beyond: no return
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(stored, dtype=np.uint16)).save(buf, format="PNG", compress_level=1)
    return COMPRESSED_DEPTH_HEADER.pack(0, quant_a, quant_b) + buf.getvalue()


def _png_uint16(png: bytes, form: str) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(png)) as image:
            mode, pixels = image.mode, np.asarray(image)
    except (UnidentifiedImageError, OSError, ValueError) as err:
        raise MessageError(f"compressedDepth image ({form!r}) does not decode: {err}") from err
    if mode not in ("I;16", "I;16B", "I") or pixels.ndim != 2:
        raise MessageError(f"compressedDepth ({form!r}) holds a {mode} image, "
                           "not 16-bit single-channel depth")
    if pixels.dtype != np.uint16:  # Pillow's 32-bit "I" mode for some 16-bit PNGs
        pixels = pixels.astype(np.uint16)
    return np.ascontiguousarray(pixels)


def ros_header(stamp: float, frame_id: str) -> Any:
    """A std_msgs/msg/Header at `stamp` seconds (the nanoseconds rounded, carried into the seconds)."""
    T = typestore().types
    sec = math.floor(stamp)
    nanosec = round((stamp - sec) * 1e9)
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
                                    frame_id=frame_id)
