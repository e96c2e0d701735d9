"""The ROS 2 RGB-D camera adapter: a camera driver's colour image, depth image registered to it, and
camera info, in CDR as zenoh-bridge-ros2dds publishes them, paired by stamp into mmr `RGBDFrame`s on
`<robot>/sensors/rgbd/<camera>`, what the vision component's `[camera] frames` input detects on.

    python -m components.ros2_rgbd etc/ros2_rgbd.toml

Colour: sensor_msgs/msg/Image in rgb8, bgr8, rgba8, bgra8 or mono8, or sensor_msgs/msg/CompressedImage
(JPEG, PNG) with `[input] color_format = "compressed"`. Depth: sensor_msgs/msg/Image in 16UC1 / mono16
(units of `[input] depth_scale` per metre; REP 118 says millimetres) or 32FC1 (metres, NaN = no return),
or image_transport's compressedDepth (PNG) with `[input] depth_format = "compressedDepth"`,
the same size as the colour image (a driver's depth aligned to colour, e.g. realsense-ros'
`aligned_depth_to_color` with `align_depth.enable:=true`). Intrinsics: the latest valid
sensor_msgs/msg/CameraInfo on `[input] info_key`, else `[input] intrinsics`. The default keys are
realsense-ros 4.x's (`/camera/camera/...`: namespace and name both `camera`); 3.x and other drivers
publish `/camera/color/image_raw` and the like.

Pairing is by stamp: a colour and a depth image at most `[input] max_skew` apart make a frame, stamped
with the colour image's time (the robot's ROS clock, the one its odometry carries); images that find no
partner are dropped and counted (`unpaired_color`, `unpaired_depth`). Images closer than 1 / `[output]
max_rate` to the previous frame are skipped before their pixels are converted (`throttled`): the
detector takes ~40 ms a frame, and a 30 Hz camera would only fill the vision component's queue.

Rejected and counted by reason: `malformed_ros2` (a payload that is not the configured message type),
`unsupported_encoding`, `bad_image` (sizes, stride and data length disagree), `bad_camera_info` (zero or
non-finite focal lengths: an uncalibrated camera), `wrong_frame` (a header frame other than `[input]
frame_id`), `bad_stamp` (a zero stamp), `no_camera_info` (a frame before a valid camera info),
`size_mismatch` (depth not registered to colour, or camera info for another size, e.g. binned),
`no_transform` and `bad_transform` (below).

A camera that moves on the robot (a head's pan and tilt): with `[mount] tf_key`, the robot's /tf and
/tf_static are followed, and each frame carries the camera body's pose on `[mount] base_frame` at its
stamp (interpolated between a joint's transforms), which the vision component uses instead of its fixed
`[camera] mount`. A frame whose pose cannot be looked up (no transforms yet, or none recent enough) is
refused as `no_transform`, naming the joint; a transform that is no rigid motion as `bad_transform`.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Annotated, Any, Literal

import msgspec
import numpy as np

from mmr.component import Component, Rejected
from mmr.config import ComponentConfig, KeyExpr, KeySegment, NonNegative, OptionalKeyExpr, Positive
from mmr.messages import Array, CameraIntrinsics, Header, MessageError, Pose6, RGBDFrame
from mmr.ros2 import (
    COLOR_ENCODINGS,
    DEPTH_ENCODINGS,
    UnsupportedEncoding,
    camera_intrinsics,
    compressed_depth_pixels,
    compressed_pixels,
    decode_input,
    image_pixels,
    stamp_seconds,
)
from mmr.tf import TransformBuffer, TransformError, TransformNotYet, camera_body, mount_of


class InputSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """`[input]`: where the camera's ROS 2 topics arrive (absolute Zenoh keys, as zenoh-bridge-ros2dds
    names them: the topic without its leading slash, e.g. /camera/color/image_raw -> camera/color/image_raw;
    a namespace or the bridge's prefix comes first)."""

    color_key: KeyExpr = "camera/camera/color/image_raw"
    """The colour image topic's key."""
    color_format: Literal["raw", "compressed"] = "raw"
    """"raw": sensor_msgs/msg/Image; "compressed": sensor_msgs/msg/CompressedImage (image_transport's
    `.../compressed` topic: JPEG or PNG)."""
    depth_key: KeyExpr = "camera/camera/aligned_depth_to_color/image_raw"
    """The depth image topic's key: depth registered to the colour image (same size, same pixels)."""
    depth_format: Literal["raw", "compressedDepth"] = "raw"
    """"raw": sensor_msgs/msg/Image; "compressedDepth": image_transport's `.../compressedDepth`
    CompressedImage (PNG; 16UC1 as stored, 32FC1 as quantised inverse depth), what bags are often
    recorded with."""
    info_key: OptionalKeyExpr = "camera/camera/color/camera_info"
    """The colour camera's sensor_msgs/msg/CameraInfo key; "" = use `intrinsics` only."""
    intrinsics: list[Positive] = msgspec.field(default_factory=list)
    """[fx, fy, cx, cy] in pixels: needed when `info_key` is "" (a camera without camera info); with an
    `info_key`, used until the first valid CameraInfo arrives."""
    depth_scale: Positive = 1000.0
    """Units per metre of integer depth images (16UC1, mono16): 1000 for millimetres (REP 118, RealSense,
    Kinect drivers); float depth (32FC1) is in metres."""
    frame_id: str = ""
    """The header frame the images must be in ("" = any): another one is rejected as `wrong_frame`."""
    max_skew: NonNegative = 0.02
    """s: the largest stamp difference between a colour image and the depth image paired with it."""
    pending: Annotated[int, msgspec.Meta(ge=1, le=100)] = 4
    """Images of each stream kept while waiting for a partner, and frames waiting for the transforms of
    their instant (`[mount]`); the oldest beyond this is dropped (an image) or placed as it can be (a
    frame)."""
    queue_size: Annotated[int, msgspec.Meta(ge=1, le=1000)] = 4
    """Inbound queue bound per topic (images are large; a full queue drops and counts in `dropped`)."""

    def __post_init__(self) -> None:
        if not self.info_key and len(self.intrinsics) != 4:
            raise ValueError("with no info_key, intrinsics = [fx, fy, cx, cy] is needed "
                             f"(got {len(self.intrinsics)} values)")
        if self.intrinsics and len(self.intrinsics) != 4:
            raise ValueError(f"intrinsics is [fx, fy, cx, cy], got {len(self.intrinsics)} values")


class OutputSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """`[output]`: the frames published."""

    camera: KeySegment = "front"
    """Published on `<robot>/sensors/rgbd/<camera>`: the vision component's `[camera] name`."""
    frame_id: str = ""
    """The frames' header frame_id ("" = the ROS images' own)."""
    max_rate: NonNegative = 10.0
    """Hz of stamp time: at most this many frames a second are published (0 = every pair)."""


class MountSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """`[mount]`: a camera that moves on the robot (on a head's pan and tilt joints) has its pose on the
    robot looked up in the robot's transforms at each image's stamp and sent with the frame, in place of
    the vision's fixed `[camera] mount`."""

    tf_key: OptionalKeyExpr = ""
    """The robot's /tf key (the bridge's "tf"): "" = the camera is fixed, the vision's `[camera] mount`."""
    tf_static_key: OptionalKeyExpr = "tf_static"
    """The robot's /tf_static key (the fixed joints on the way from the base to the camera)."""
    base_frame: str = "base_link"
    """The robot's base frame: the vision's mounts are poses on it."""
    camera_frame: str = ""
    """The camera's frame in the transforms ("" = the images' header frame); an optical frame
    (`..._optical_frame`, z forward) is turned to the camera body's axes (x forward), as the mount wants."""
    max_extrapolation: NonNegative = 0.1
    """s: an image after a moving joint's newest transform by up to this waits for the transform of its
    instant (over a bridge, topics need not arrive in time order), or takes the newest when the next
    colour and depth pair comes first, or the component stops (`waited_for_transforms` counts them; at
    most `[input] pending` wait); later ones are refused as `no_transform`."""
    horizon: Positive = 10.0
    """s of each moving joint's transforms kept for images that arrive late."""


class Ros2RgbdConfig(ComponentConfig):
    input: InputSection = msgspec.field(default_factory=InputSection)
    output: OutputSection = msgspec.field(default_factory=OutputSection)
    mount: MountSection = msgspec.field(default_factory=MountSection)

    def __post_init__(self) -> None:
        inp = self.input
        for key, fmt, table_key, wanted, suffix in (
                (inp.color_key, inp.color_format, "color_format", "compressed", "/compressed"),
                (inp.depth_key, inp.depth_format, "depth_format", "compressedDepth", "/compressedDepth")):
            if key.endswith(suffix) and fmt != wanted:  # image_transport's topics: raw would not decode
                raise ValueError(f"input.{table_key} = {fmt!r} for {key!r}, an image_transport {wanted} "
                                 f"topic: set input.{table_key} = {wanted!r}")
        rate, skew = self.output.max_rate, self.input.max_skew
        if rate > 0 and skew >= 1.0 / rate:
            raise ValueError(f"input.max_skew = {skew} s is not below 1 / output.max_rate = {1.0 / rate:.3f} "
                             "s: images of consecutive frames would pair, and the rate would not hold")


class _Image(msgspec.Struct):
    stamp: float
    frame_id: str
    pixels: np.ndarray


class CameraAdapter:
    """The adapter's work without its transport: `on_color`, `on_depth` take CDR payloads and return the
    RGBDFrame a new pair makes (or None); `on_info` keeps the intrinsics. Bad input raises `Rejected`;
    what happened is counted in `counts`. With `[mount] tf_key`, a frame newer than the head's latest
    transform waits for the transform of its instant (`on_transforms`); `take_ready()` gives the frames
    that were waiting and are ready now, and `take_late_rejections()` those that could not be placed."""

    def __init__(self, config: Ros2RgbdConfig) -> None:
        self.config = config
        self.counts: dict[str, int] = {}
        inp = config.input
        self.intrinsics: tuple[float, float, float, float, int, int] | None = (
            (*inp.intrinsics, 0, 0) if inp.intrinsics else None  # type: ignore[assignment]
        )
        self._waiting: dict[str, deque[_Image]] = {"color": deque(), "depth": deque()}
        self._last_published: float | None = None
        self._info_problem = ""  # why the last CameraInfo was refused
        self._seq = 0
        self.transforms = TransformBuffer(horizon=config.mount.horizon,
                                          max_extrapolation=config.mount.max_extrapolation)
        self._awaiting: deque[tuple[RGBDFrame, str]] = deque()  # frames (and their TF frame) without a pose
        self._ready: list[RGBDFrame] = []
        self._late: list[Rejected] = []

    def count(self, name: str, n: int = 1) -> None:
        self.counts[name] = self.counts.get(name, 0) + n

    # --- inputs ---------------------------------------------------------------------------------------

    def on_info(self, payload: bytes) -> None:
        info = decode_input(payload, "sensor_msgs/msg/CameraInfo")
        try:
            self.intrinsics = camera_intrinsics(info)
        except MessageError as err:
            self._info_problem = str(err)
            kept = "; frames go on with the last valid one" if self.intrinsics is not None else ""
            raise Rejected("bad_camera_info", f"{err}{kept}") from err
        self.count("camera_infos")

    def on_transforms(self, payload: bytes, *, static: bool) -> None:
        msg = decode_input(payload, "tf2_msgs/msg/TFMessage")
        self.count("static_transforms" if static else "transforms")
        try:
            self.transforms.add_message(msg, static=static)
        except TransformError as err:  # its good transforms are in
            raise Rejected("bad_transform", str(err)) from err
        finally:
            self._settle(wait=True)  # what arrived of the message may be what a frame waits for

    def flush(self) -> None:
        """Places the frames still waiting with the transforms there are (at the end: nothing will come)."""
        self._settle(wait=False)

    def take_ready(self) -> list[RGBDFrame]:
        """The frames that waited for their transforms and now have their pose, oldest first."""
        ready, self._ready = self._ready, []
        return ready

    def take_late_rejections(self) -> list[Rejected]:
        """The waiting frames that could not be placed after all (`no_transform`)."""
        late, self._late = self._late, []
        return late

    def on_color(self, payload: bytes) -> RGBDFrame | None:
        return self._arrived("color", payload, self.config.input.color_format)

    def on_depth(self, payload: bytes) -> RGBDFrame | None:
        return self._arrived("depth", payload, self.config.input.depth_format)

    def _arrived(self, stream: str, payload: bytes, fmt: str) -> RGBDFrame | None:
        msgtype, convert = _IMAGE_READERS[stream, fmt]
        msg = decode_input(payload, msgtype)
        self.count(f"{stream}_images")
        want = self.config.input.frame_id
        if want and msg.header.frame_id != want:
            raise Rejected("wrong_frame", f"image in frame {msg.header.frame_id!r}, expected {want!r}")
        t = stamp_seconds(msg.header)
        if t <= 0:  # a driver that does not stamp (or a simulated camera before /clock)
            raise Rejected("bad_stamp", f"image stamp {t}: images need their capture time")
        if self._too_soon(t):  # before its pixels are converted: most of a fast camera's images end here
            self.count("throttled")
            return None
        return self._pair(stream, _Image(t, str(msg.header.frame_id), _pixels(convert, msg)))

    def _too_soon(self, t: float) -> bool:
        """Whether an image at `t` cannot belong to the next frame `max_rate` allows: it is less than the
        rate's period, less `max_skew` (so that both images of a pair fall on the same side), after the
        last frame. Stamps going back (a bag played again) start the rate anew."""
        rate, last = self.config.output.max_rate, self._last_published
        if rate <= 0 or last is None:
            return False
        return 0 <= t - last < 1.0 / rate - self.config.input.max_skew

    # --- pairing --------------------------------------------------------------------------------------

    def _pair(self, stream: str, image: _Image) -> RGBDFrame | None:
        """Keeps `image` until a partner of the other stream within `max_skew` is there; the pair's
        older images of both streams can no longer pair better and are dropped, counted."""
        other = "depth" if stream == "color" else "color"
        mine, theirs = self._waiting[stream], self._waiting[other]
        partner = min(theirs, key=lambda o: abs(o.stamp - image.stamp), default=None)
        if partner is None or abs(partner.stamp - image.stamp) > self.config.input.max_skew:
            mine.append(image)
            while len(mine) > self.config.input.pending:
                mine.popleft()
                self.count(f"unpaired_{stream}")
            return None
        self._drop_until(other, partner)
        self._drop_older(stream, image.stamp)
        color, depth = (image, partner) if stream == "color" else (partner, image)
        return self._frame(color, depth)

    def _drop_until(self, stream: str, partner: _Image) -> None:
        queue = self._waiting[stream]
        while queue:
            head = queue.popleft()
            if head is partner:
                return
            self.count(f"unpaired_{stream}")

    def _drop_older(self, stream: str, stamp: float) -> None:
        queue = self._waiting[stream]
        kept = [o for o in queue if o.stamp > stamp]
        if len(kept) < len(queue):
            self.count(f"unpaired_{stream}", len(queue) - len(kept))
        queue.clear()
        queue.extend(kept)

    def _frame(self, color: _Image, depth: _Image) -> RGBDFrame | None:
        if color.pixels.shape[:2] != depth.pixels.shape:
            raise Rejected("size_mismatch", f"colour {color.pixels.shape[1]} x {color.pixels.shape[0]}, "
                           f"depth {depth.pixels.shape[1]} x {depth.pixels.shape[0]}: the depth must be "
                           "registered to the colour image (e.g. realsense-ros' aligned_depth_to_color)")
        if self.intrinsics is None:
            last = f" (the last was refused: {self._info_problem})" if self._info_problem else ""
            raise Rejected("no_camera_info", f"a frame at t={color.stamp} before a valid CameraInfo on "
                           f"{self.config.input.info_key!r}{last}")
        fx, fy, cx, cy, width, height = self.intrinsics
        if width and height and (width, height) != (color.pixels.shape[1], color.pixels.shape[0]):
            raise Rejected("size_mismatch", f"camera info for {width} x {height}, images of "
                           f"{color.pixels.shape[1]} x {color.pixels.shape[0]}")
        out = self.config.output
        frame = RGBDFrame(
            header=Header(stamp=color.stamp, frame_id=out.frame_id or color.frame_id, seq=self._seq + 1),
            intrinsics=CameraIntrinsics(fx=fx, fy=fy, cx=cx, cy=cy),
            depth=Array.from_numpy(depth.pixels),
            depth_scale=self.config.input.depth_scale,
            color=Array.from_numpy(color.pixels),
        )
        if self.config.mount.tf_key:
            tf_frame = self.config.mount.camera_frame or color.frame_id
            self._settle(wait=False, before=color.stamp)  # a newer image: the older ones wait no longer
            try:
                mount = None if self._awaiting else self._mount_at(color.stamp, tf_frame, wait=True)
            except TransformNotYet:
                mount = None
            if mount is None:  # its pose comes with the transforms of its instant (or the next image)
                self._awaiting.append((frame, tf_frame))
                self.count("waited_for_transforms")
                while len(self._awaiting) > self.config.input.pending:
                    self._place(*self._awaiting.popleft(), wait=False)
            else:
                frame = msgspec.structs.replace(frame, mount=mount)
        self._last_published = color.stamp
        self._seq += 1
        if self.config.mount.tf_key and frame.mount is None:
            return None  # counted in frames when placed
        self.count("frames")
        return frame

    def _mount_at(self, stamp: float, tf_frame: str, *, wait: bool) -> Pose6:
        """The camera body's pose on the base at `stamp` (TransformNotYet: its transform may still come)."""
        cfg = self.config.mount
        try:
            pose = self.transforms.between(cfg.base_frame, tf_frame, stamp, wait=wait)
        except TransformNotYet:
            raise
        except TransformError as err:
            nothing = (f" (nothing has come on {cfg.tf_key!r} yet)" if not self.counts.get("transforms")
                       else "") + (f" (nothing has come on {cfg.tf_static_key!r} yet)"
                                   if cfg.tf_static_key and not self.counts.get("static_transforms") else "")
            raise Rejected("no_transform", f"the camera's pose at t={stamp:.3f}: {err}{nothing}") from err
        return mount_of(camera_body(pose, tf_frame)[0])

    def _settle(self, *, wait: bool, before: float = math.inf) -> None:
        """Places the waiting frames (older than `before`) whose transforms are there, oldest first; with
        `wait=False` the newest transform within `max_extrapolation` serves too."""
        while self._awaiting and self._awaiting[0][0].header.stamp < before:
            try:
                self._place(*self._awaiting[0], wait=wait)
            except TransformNotYet:
                return
            self._awaiting.popleft()

    def _place(self, frame: RGBDFrame, tf_frame: str, *, wait: bool) -> None:
        try:
            mount = self._mount_at(frame.header.stamp, tf_frame, wait=wait)
        except Rejected as err:
            self._late.append(err)
            return
        self.count("frames")
        self._ready.append(msgspec.structs.replace(frame, mount=mount))


_IMAGE_READERS: dict[tuple[str, str], tuple[str, Any]] = {
    # (stream, its [input] format) -> the ROS 2 message type and what reads its pixels
    ("color", "raw"): ("sensor_msgs/msg/Image", lambda m: image_pixels(m, COLOR_ENCODINGS)),
    ("color", "compressed"): ("sensor_msgs/msg/CompressedImage", compressed_pixels),
    ("depth", "raw"): ("sensor_msgs/msg/Image", lambda m: image_pixels(m, DEPTH_ENCODINGS)),
    ("depth", "compressedDepth"): ("sensor_msgs/msg/CompressedImage", compressed_depth_pixels),
}


def _pixels(convert: Any, msg: Any) -> np.ndarray:
    try:
        return convert(msg)
    except UnsupportedEncoding as err:
        raise Rejected("unsupported_encoding", str(err)) from err
    except MessageError as err:
        raise Rejected("bad_image", str(err)) from err


class Ros2Rgbd(Component[Ros2RgbdConfig]):
    """ROS 2 colour + depth + camera info (CDR, from zenoh-bridge-ros2dds) -> mmr RGBDFrame on
    `<robot>/sensors/rgbd/<camera>`. The work is `CameraAdapter`'s."""

    config_type = Ros2RgbdConfig

    def prepare(self) -> None:
        self.adapter = CameraAdapter(self.config)

    def setup(self) -> None:
        inp = self.config.input
        # Frames are a sensor stream: under load the newest matters, so the publisher drops, not blocks.
        self.out = self.publisher(self.key("sensors", "rgbd", self.config.output.camera), block=False)
        # a camera publishes many times a second: silence on a key means a wrong key or no driver
        self.subscribe_raw(inp.color_key, self._publishing(self.adapter.on_color), queue_size=inp.queue_size,
                           expected=True)
        self.subscribe_raw(inp.depth_key, self._publishing(self.adapter.on_depth), queue_size=inp.queue_size,
                           expected=True)
        if inp.info_key:
            self.subscribe_raw(inp.info_key, lambda payload, _key: self.adapter.on_info(payload),
                               expected=True)
        mount = self.config.mount
        if mount.tf_key:  # the moving joints are published all the time; the fixed ones once, latched
            self.subscribe_raw(mount.tf_key, self._transforms(static=False), expected=True)
            if mount.tf_static_key:  # sent once at the robot's start: fetched from the bridge's cache
                self.subscribe_raw(mount.tf_static_key, self._transforms(static=True), expected=True,
                                   latched=True)

    def _transforms(self, *, static: bool) -> Any:
        def on_payload(payload: bytes, _key: str) -> None:
            try:
                self.adapter.on_transforms(payload, static=static)
            finally:
                self._publish_settled()

        return on_payload

    def teardown(self) -> None:
        self.adapter.flush()  # frames waiting for transforms that will not come now: as they can be
        self._publish_settled()

    def _publish_settled(self) -> None:
        """The frames that waited for their transforms: published, or rejected, in their order."""
        for frame in self.adapter.take_ready():
            self.out.put(frame)
        for err in self.adapter.take_late_rejections():
            self.reject(err.reason, err.detail)

    def _publishing(self, handle: Any) -> Any:
        def on_payload(payload: bytes, _key: str) -> None:
            try:
                frame = handle(payload)
            finally:  # older frames that an image let go: before it
                self._publish_settled()
            if frame is not None:
                self.out.put(frame)

        return on_payload

    def extra_counters(self) -> dict[str, int]:
        adapter = getattr(self, "adapter", None)
        return dict(adapter.counts) if adapter is not None else {}
