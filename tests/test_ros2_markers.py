"""The fused objects back into ROS 2: over real Zenoh, the MPI's FusedSet becomes a CDR MarkerArray (each
object's uncertainty box and label, after a DELETEALL) and a PoseArray of the persons, on the keys
zenoh-bridge-ros2dds forwards to ROS 2 topics; bad sets and objects are counted, not published."""

from __future__ import annotations

import math
import time
from pathlib import Path

import msgspec
import pytest
from support import wait_for

from components.ros2_markers.component import Ros2Markers, Ros2MarkersConfig, label
from mmr import messages
from mmr.config import load
from mmr.messages import FusedObjectMsg, FusedSet, Header
from mmr.ros2 import decode_cdr, typestore
from mmr.transport import Transport, TransportConfig

ROOT = Path(__file__).resolve().parents[1]


def fused(uid: int, kind: str, x: float, y: float, *, ident: str = "unknown", z: float = 0.0,
          ez: float = -1.0, yaw_err: float = -1.0) -> FusedObjectMsg:
    return FusedObjectMsg(id=ident, c_id=1.0 if ident != "unknown" else 0.0, type=kind, c_type=0.99,
                          pose=(x, y, z, 0.5, 0.0, 0.0), pose_err=(0.1, 0.2, ez, yaw_err, -1.0, -1.0),
                          t=12.5, source="lidar", uid=uid, sources=["lidar"])


def fused_set(objects: list[FusedObjectMsg], stamp: float = 12.5) -> bytes:
    return messages.encode(FusedSet(header=Header(stamp=stamp, frame_id="world", seq=1), iteration=1,
                                    objects=objects))


def test_the_fused_set_is_drawn_for_rviz_and_its_persons_listed(runtime_port: int) -> None:
    cfg = load(ROOT / "etc" / "ros2_markers.toml", Ros2MarkersConfig)
    cfg = msgspec.structs.replace(
        cfg, component=msgspec.structs.replace(cfg.component, robot="r8", heartbeat_period=0.2),
        output=msgspec.structs.replace(cfg.output, markers_key="r8_ros/markers", persons_key="r8_ros/persons",
                                       max_rate=0.5),
        transport=TransportConfig(port=runtime_port))
    T = typestore().types
    M = T["visualization_msgs/msg/Marker"]
    with Transport(TransportConfig(port=runtime_port), role="spoke") as tr, Ros2Markers(cfg) as comp:
        arrays: list = []
        persons: list = []
        tr.subscriber("r8_ros/markers", lambda s: arrays.append(
            decode_cdr(s.payload.to_bytes(), "visualization_msgs/msg/MarkerArray")))
        tr.subscriber("r8_ros/persons", lambda s: persons.append(
            decode_cdr(s.payload.to_bytes(), "geometry_msgs/msg/PoseArray")))
        pub = tr.publisher("r8/mpi/objects")
        wait_for(lambda: pub.matching_status.matching, 5, "the component's subscription")
        time.sleep(0.3)  # the component's publishers meet our subscribers
        ale = fused(3, "person", 1.0, 2.0, ident="Ale")
        chair = fused(5, "chair", 2.2, 0.9, z=0.45, ez=0.4, yaw_err=0.1)
        broken = fused(7, "person", math.nan, 0.0)
        pub.put(fused_set([ale, chair, broken]))
        wait_for(lambda: arrays and persons, 5, "a marker array and the persons")
        pub.put(fused_set([ale]))  # within 1 / 0.5 Hz: skipped
        pub.put(b"\x93not a fused set")
        wait_for(lambda: comp.status().counters.get("throttled") == 1
                 and comp.status().rejected == {"malformed": 1}, 5, "the skip and the rejection counted")
        (array,) = arrays
        clear, *drawn = array.markers
        assert clear.action == M.DELETEALL  # forgotten objects leave the view
        assert clear.header.frame_id == "odom" and clear.header.stamp.sec == 12
        assert clear.header.stamp.nanosec == 500_000_000
        boxes = {m.id: m for m in drawn if m.type == M.CUBE}
        texts = {m.id: m for m in drawn if m.type == M.TEXT_VIEW_FACING}
        assert set(boxes) == {6, 10} and set(texts) == {7, 11}  # 2 uid and 2 uid + 1; the NaN one left out
        person_box = boxes[6]
        assert (person_box.pose.position.x, person_box.pose.position.y) == (1.0, 2.0)
        assert (person_box.scale.x, person_box.scale.y) == pytest.approx((0.2, 0.4))  # 2 x the pose error
        assert person_box.scale.z == pytest.approx(1.7)  # height unknown: a person's, from the floor
        assert person_box.pose.position.z == pytest.approx(0.85)
        assert person_box.pose.orientation.w == pytest.approx(1.0)  # yaw unknown: not turned
        chair_box = boxes[10]
        assert chair_box.pose.position.z == pytest.approx(0.45) and chair_box.scale.z == pytest.approx(0.8)
        assert chair_box.pose.orientation.z == pytest.approx(math.sin(0.25))  # its yaw, 0.5 rad
        assert (chair_box.color.r, chair_box.color.a) == pytest.approx((1.0, 0.5))
        assert texts[7].text == "person 99% Ale 100% #3" and texts[11].text == "chair 99% #5"
        (people,) = persons
        assert [(p.position.x, p.position.y) for p in people.poses] == [(1.0, 2.0)]
        assert comp.status().counters["not_finite"] == 1


def test_labels_name_what_is_known() -> None:
    assert label(fused(1, "person", 0, 0)) == "person 99% #1"
    assert label(fused(2, "person", 0, 0, ident="Ale")) == "person 99% Ale 100% #2"
