"""mmr.messages: every stream's schema round-trips; bad payloads fail with a precise reason."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mmr import messages as m

H = m.Header(stamp=12.5, frame_id="world", seq=3)
INTR = m.CameraIntrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5)
OBJ = m.ObjectMsg(id="alice", c_id=1.0, type="person", c_type=0.8, pose=(1.0, 2.0, 0.0, 0.5, 0.0, 0.0),
                  pose_err=(0.1, 0.1, -1.0, 0.2, -1.0, -1.0), t=12.5, source="rfid")
FUSED = m.FusedObjectMsg(**msgspec.structs.asdict(OBJ), uid=7, sources=["rfid", "lidar"])

EXAMPLES = [
    m.LaserScan(header=H, angle_min=-2.0, angle_increment=0.01, range_min=0.05, range_max=25.0,
                ranges=m.Array.from_numpy(np.linspace(0.5, 3.0, 400, dtype=np.float32))),
    m.RGBDFrame(header=H, intrinsics=INTR, depth=m.Array.from_numpy(np.zeros((4, 5), np.uint16)),
                color=m.Array.from_numpy(np.zeros((4, 5, 3), np.uint8))),
    m.Detections2D(header=H, detections=[m.Detection2D(label="chair", score=0.7, box=(1, 2, 30, 40))],
                   intrinsics=INTR),
    m.RfidReads(header=H, reads=[m.RfidRead(epc="E200", antenna=1, rssi_dbm=-61.5, t=12.4)]),
    m.FaceIdResult(header=H, faces=[m.FaceId(box=(10, 10, 50, 60), identity="alice", score=0.93)]),
    m.Odometry(header=H, x=1.0, y=-1.0, yaw=0.3),
    m.DetectedObjects(header=H, objects=[OBJ]),
    m.FusedSet(header=H, iteration=42, objects=[FUSED]),
    m.FusedEvents(header=H, iteration=42,
                  events=[m.FusedEvent(kind="created", uid=7, object=FUSED),
                          m.FusedEvent(kind="removed", uid=8, reason="merged", into=7)]),
    m.ComponentStatus(component="mpi", state="running", t=1.0, period=0.1, counters={"received": 5},
                      rejected={"malformed": 1}, parameters={"fusion.theta": "2.0"}, pid=123),
    m.GroundTruth(header=H, robot=(0.0, 0.0, 0.0),
                  objects=[m.GroundTruthObject(name="p1", id="alice", type="person",
                                               pose=(1, 2, 0, 0, 0, 0))]),
]


@pytest.mark.parametrize("message", EXAMPLES, ids=lambda x: type(x).__name__)
def test_every_message_round_trips_and_decodes_by_its_tag(message: object) -> None:
    payload = m.encode(message)
    assert m.decode(payload, type(message)) == message
    assert m.decode_any(payload) == message
    assert msgspec.msgpack.decode(payload)["v"] == m.SCHEMA_VERSION


@pytest.mark.parametrize("message", EXAMPLES, ids=lambda x: type(x).__name__)
def test_truncated_payloads_fail_naming_the_type(message: object) -> None:
    payload = m.encode(message)
    for cut in (1, len(payload) // 2, len(payload) - 1):
        with pytest.raises(m.MessageError, match=type(message).__name__):
            m.decode(payload[:cut], type(message))


def test_wrong_type_and_unknown_version_say_so() -> None:
    scan = m.encode(EXAMPLES[0])
    with pytest.raises(m.MessageError, match=r"DetectedObjects: Invalid value 'laser_scan' - at `\$.kind`"):
        m.decode(scan, m.DetectedObjects)
    future = msgspec.msgpack.encode({**msgspec.to_builtins(EXAMPLES[6]), "v": 99})
    with pytest.raises(m.MessageError, match=r"unknown schema version 99 \(this build reads 1\)"):
        m.decode(future, m.DetectedObjects)
    changed = msgspec.msgpack.encode({**msgspec.to_builtins(EXAMPLES[6]), "v": 2, "new_field": [1, 2]})
    with pytest.raises(m.MessageError, match="unknown schema version 2"):
        m.decode(changed, m.DetectedObjects)
    bad_pose = msgspec.to_builtins(EXAMPLES[6])
    bad_pose["objects"][0]["pose"] = [1.0, 2.0]
    with pytest.raises(m.MessageError, match=r"at `\$.objects\[0\].pose`"):
        m.decode(msgspec.msgpack.encode(bad_pose), m.DetectedObjects)


def test_array_checks_dtype_shape_and_size() -> None:
    a = m.Array.from_numpy(np.arange(6, dtype=np.float32).reshape(2, 3))
    assert a.to_numpy().tolist() == [[0, 1, 2], [3, 4, 5]]
    with pytest.raises(m.MessageError, match=r"20 bytes for shape \(2, 3\) of float32 \(expected 24\)"):
        m.Array(dtype="float32", shape=(2, 3), data=a.data[:20]).to_numpy()
    with pytest.raises(m.MessageError, match="unknown dtype 'complex64'"):
        m.Array(dtype="complex64", shape=(1,), data=b"12345678").to_numpy()
    with pytest.raises(m.MessageError, match="not one of"):
        m.Array.from_numpy(np.zeros(3, dtype=np.int64))
    # shapes whose element count overflows 64 bits (legal on the wire) are the codec's error too
    for shape in [(2**62, 4), (2**63, 2), (2**64 - 1,), (2**40, 0)]:
        with pytest.raises(m.MessageError, match="exceeds"):
            m.Array(dtype="float32", shape=shape, data=b"").to_numpy()
    assert m.Array(dtype="uint8", shape=(0, 5), data=b"").to_numpy().shape == (0, 5)


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=200, deadline=None)
@given(pose=st.tuples(*[finite] * 6), err=st.tuples(*[finite] * 6), c=st.floats(0, 1), t=finite,
       ident=st.text(min_size=1, max_size=20), seq=st.integers(0, 2**63 - 1))
def test_objects_round_trip_exactly(pose: tuple, err: tuple, c: float, t: float, ident: str,
                                    seq: int) -> None:
    obj = m.ObjectMsg(id=ident, c_id=c, type="chair", c_type=c, pose=pose, pose_err=err, t=t, source="s")
    msg = m.DetectedObjects(header=m.Header(stamp=t, frame_id="world", seq=seq), objects=[obj])
    back = m.decode(m.encode(msg), m.DetectedObjects)
    assert back == msg and all(math.isfinite(v) for v in back.objects[0].pose)


@settings(max_examples=300, deadline=None)
@given(junk=st.binary(max_size=200))
def test_random_bytes_never_escape_as_anything_but_message_error(junk: bytes) -> None:
    try:
        m.decode(junk, m.DetectedObjects)
    except m.MessageError:
        pass
