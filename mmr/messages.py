"""Typed schemas of every stream, encoded as MessagePack (msgspec), with a schema version.

Every message is a tagged struct: the MessagePack map carries `kind` (the struct's tag) and `v` (the
schema version), so a recording or a bridge can decode any stream without knowing its type first.
Large arrays (ranges, depth, images) travel as `Array`: raw bytes with dtype and shape.

Decoding validates structure and types and raises `MessageError` naming what is wrong; meaning
(finite numbers, confidences in [0, 1]) is checked where it matters, e.g. the MPI's object validation.

    payload = encode(LaserScan(...))
    scan = decode(payload, LaserScan)    # or decode_any(payload)
"""

from __future__ import annotations

import math
from typing import Any, Literal, TypeVar, Union

import msgspec
import numpy as np

SCHEMA_VERSION = 1

T = TypeVar("T")


class MessageError(ValueError):
    """A payload that cannot be decoded: truncated, of the wrong type, or of an unknown version."""


class _Message(msgspec.Struct, tag_field="kind", kw_only=True, omit_defaults=False):
    v: int = SCHEMA_VERSION


# --- building blocks -----------------------------------------------------------------------------


class Header(msgspec.Struct, kw_only=True):
    stamp: float  # perception time, seconds (the sensor's or the simulation's clock)
    frame_id: str  # the frame the data is expressed in (REP-103 axes)
    seq: int = 0


_DTYPES = {"uint8", "uint16", "int16", "int32", "float32", "float64"}
_MAX_DIMENSION = 2**31  # longer than any image, scan or cloud axis; far larger ones overflow numpy


class Array(msgspec.Struct, kw_only=True):
    """A numpy array as raw little-endian bytes with its dtype and shape."""

    dtype: str
    shape: tuple[int, ...]
    data: bytes

    @classmethod
    def from_numpy(cls, array: np.ndarray) -> Array:
        a = np.ascontiguousarray(array)
        if a.dtype.name not in _DTYPES:
            raise MessageError(f"Array: dtype {a.dtype.name} is not one of {sorted(_DTYPES)}")
        data = a.astype(a.dtype.newbyteorder("<"), copy=False).tobytes()  # one copy, not two
        return cls(dtype=a.dtype.name, shape=tuple(int(s) for s in a.shape), data=data)

    def to_numpy(self) -> np.ndarray:
        if self.dtype not in _DTYPES:
            raise MessageError(f"Array: unknown dtype {self.dtype!r}")
        if any(s < 0 for s in self.shape):
            raise MessageError(f"Array: negative dimension in shape {self.shape}")
        if any(s > _MAX_DIMENSION for s in self.shape):
            raise MessageError(f"Array: a dimension of shape {self.shape} exceeds {_MAX_DIMENSION}")
        dtype = np.dtype(self.dtype).newbyteorder("<")
        expected = math.prod(self.shape) * dtype.itemsize  # Python ints: no overflow to a small number
        if len(self.data) != expected:
            raise MessageError(
                f"Array: {len(self.data)} bytes for shape {self.shape} of {self.dtype} (expected {expected})"
            )
        return np.frombuffer(self.data, dtype=dtype).reshape(self.shape)


class CameraIntrinsics(msgspec.Struct, kw_only=True):
    fx: float
    fy: float
    cx: float
    cy: float


class Pose6(msgspec.Struct, array_like=True):
    """(x, y, z, yaw, pitch, roll): metres and radians."""

    x: float
    y: float
    z: float
    yaw: float
    pitch: float
    roll: float


# --- raw sensor data -----------------------------------------------------------------------------


class LaserScan(_Message, tag="laser_scan"):
    header: Header
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: Array  # float32, shape (n,)


class RGBDFrame(_Message, tag="rgbd_frame"):
    header: Header
    intrinsics: CameraIntrinsics
    depth: Array | None = None  # uint16 (scaled by depth_scale) or float32 metres, shape (h, w)
    depth_scale: float = 1000.0  # depth units per metre for integer depth images
    color: Array | None = None  # uint8, shape (h, w, 3), RGB
    # The camera body's pose on the robot at the stamp, when it moves (a camera on a head: the ROS 2
    # camera adapter's [mount] from /tf); None: the vision's configured [camera] mount.
    mount: Pose6 | None = None


class Detection2D(msgspec.Struct, kw_only=True):
    label: str  # the detector's class name
    score: float
    box: tuple[float, float, float, float]  # x_min, y_min, x_max, y_max in pixels


class Detections2D(_Message, tag="detections_2d"):
    """2D boxes from an upstream detector (the paper's NCS2), with the depth image they belong to."""

    header: Header
    detections: list[Detection2D]
    intrinsics: CameraIntrinsics
    depth: Array | None = None
    depth_scale: float = 1000.0
    mount: Pose6 | None = None  # as RGBDFrame's: the camera's pose on the robot when it moves


class RfidRead(msgspec.Struct, kw_only=True):
    epc: str
    antenna: int
    rssi_dbm: float
    t: float


class RfidReads(_Message, tag="rfid_reads"):
    header: Header
    reads: list[RfidRead]


class FaceId(msgspec.Struct, kw_only=True):
    box: tuple[float, float, float, float]  # in the face camera's image, pixels
    identity: str  # "unknown" when the device does not recognise the face
    score: float  # the faceprint score, [0, 1]


class FaceIdResult(_Message, tag="faceid_result"):
    """What a face-ID device (RealSense ID) outputs: face boxes with identity and score."""

    header: Header
    faces: list[FaceId]
    intrinsics: CameraIntrinsics | None = None
    depth: Array | None = None  # a depth image registered to the face camera, when there is one
    depth_scale: float = 1000.0


class Odometry(_Message, tag="odometry"):
    header: Header  # frame_id: the fixed frame (odom/world)
    x: float
    y: float
    yaw: float
    vx: float = 0.0
    vy: float = 0.0
    vyaw: float = 0.0


# --- objects ------------------------------------------------------------------------------------


class ObjectMsg(msgspec.Struct, kw_only=True):
    """The paper's object O = (id, C_id, type, C_type, p, p_err, t), plus its source."""

    id: str
    c_id: float
    type: str
    c_type: float
    pose: tuple[float, float, float, float, float, float]
    pose_err: tuple[float, float, float, float, float, float]
    t: float
    source: str = ""


class DetectedObjects(_Message, tag="detected_objects"):
    """One generator's objects from one perception (a scan, a frame, a window of reads)."""

    header: Header
    objects: list[ObjectMsg]


class FusedObjectMsg(ObjectMsg, kw_only=True):
    uid: int
    sources: list[str] = []


class FusedSet(_Message, tag="fused_set"):
    """The MPI's whole fused set O_i after iteration `iteration`."""

    header: Header
    iteration: int
    objects: list[FusedObjectMsg]
    run: int = 0
    """One start of the MPI (random, drawn at each start; 0: not said). Uids and iterations count within
    a run: a consumer that sees another run knows the MPI restarted and its uids began again."""


class FusedEvent(msgspec.Struct, kw_only=True):
    kind: Literal["created", "updated", "removed"]
    uid: int
    object: FusedObjectMsg | None = None  # None for removed
    reason: str = ""  # for removed: "forgotten" or "merged" (into the object `into`)
    into: int = 0  # for a merge: the uid of the object that absorbed this one


class FusedEvents(_Message, tag="fused_events"):
    header: Header
    iteration: int
    events: list[FusedEvent]
    run: int = 0
    """As FusedSet's."""


# --- monitoring and evaluation --------------------------------------------------------------------


class ComponentStatus(_Message, tag="component_status"):
    """A component's heartbeat: robocomp's CommonBehavior (state, period, parameters) plus counters."""

    component: str
    state: str  # "starting", "running", "stopping", "failed"
    t: float  # wall-clock time of the heartbeat
    period: float  # seconds between the component's compute cycles (0 for event-driven)
    counters: dict[str, int]  # received, published, dropped, ...
    rejected: dict[str, int]  # rejected inputs by reason
    parameters: dict[str, str] = {}
    pid: int = 0


class LaunchedComponent(msgspec.Struct, kw_only=True):
    name: str  # the deployment entry's
    status_key: str  # where its heartbeats come
    pid: int  # its current process (0: none running)
    state: str  # the launcher's view: "running", "exited", "failed" (not restarted), "restart in 1.0s"
    restarts: int
    last_exit: str  # "exited with code 1", "killed by signal SIGKILL", ... ("" before any)


class LauncherStatus(_Message, tag="launcher_status"):
    """What a launcher knows of its components beyond their heartbeats (processes, restarts, exits),
    answered on `mmr/launcher/<deployment name>`, for `mmr status` in another terminal."""

    deployment: str
    pid: int
    t: float  # wall-clock time of the answer
    components: list[LaunchedComponent]


class GroundTruthObject(msgspec.Struct, kw_only=True):
    name: str  # the scenario's name for it
    id: str
    type: str
    pose: tuple[float, float, float, float, float, float]
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)


class GroundTruth(_Message, tag="ground_truth"):
    header: Header
    robot: tuple[float, float, float]  # x, y, yaw in the fixed frame
    objects: list[GroundTruthObject]
    scenario: str = ""  # the name of the scenario this is the truth of ("": recorded before it was said)


AnyMessage = Union[  # noqa: UP007 (msgspec needs a runtime union of the tagged structs)
    LaserScan, RGBDFrame, Detections2D, RfidReads, FaceIdResult, Odometry, DetectedObjects, FusedSet,
    FusedEvents, ComponentStatus, GroundTruth, LauncherStatus,
]

# --- encoding -------------------------------------------------------------------------------------

_encoder = msgspec.msgpack.Encoder()
_decoders: dict[Any, msgspec.msgpack.Decoder] = {}


def encode(message: _Message) -> bytes:
    return _encoder.encode(message)


def _decoder(kind: Any) -> msgspec.msgpack.Decoder:
    dec = _decoders.get(kind)
    if dec is None:
        dec = _decoders[kind] = msgspec.msgpack.Decoder(kind)
    return dec


def decode(payload: bytes | bytearray | memoryview, kind: type[T]) -> T:
    """Decodes a payload as message type `kind`; raises MessageError with the reason."""
    try:
        message = _decoder(kind).decode(payload)
    except msgspec.DecodeError as err:
        version = _peek_version(payload)
        if version is not None and version != SCHEMA_VERSION:
            raise MessageError(
                f"{kind.__name__}: unknown schema version {version} (this build reads {SCHEMA_VERSION})"
            ) from err
        raise MessageError(f"{kind.__name__}: {err}") from err
    if message.v != SCHEMA_VERSION:
        raise MessageError(
            f"{kind.__name__}: unknown schema version {message.v} (this build reads {SCHEMA_VERSION})"
        )
    return message


def decode_any(payload: bytes | bytearray | memoryview) -> AnyMessage:
    """Decodes a payload of any message type (by its `kind` tag)."""
    try:
        return decode(payload, AnyMessage)  # type: ignore[arg-type]
    except MessageError as err:  # named after the union ("Union: ..."), which says nothing
        reason = str(err).removeprefix("Union: ")
        if reason.startswith("unknown schema version"):  # an mmr message, of another build
            raise MessageError(f"an mmr message of an {reason}") from err
        raise MessageError(f"not an mmr message: {reason}") from err


def _peek_version(payload: bytes | bytearray | memoryview) -> int | None:
    try:
        raw = msgspec.msgpack.decode(payload)
    except msgspec.DecodeError:
        return None
    v = raw.get("v") if isinstance(raw, dict) else None
    return v if isinstance(v, int) else None
