"""Laser scans (and leg labels) out of ROS1 and ROS2 bags, through PyPI `rosbags` (no ROS install; opening
and topics: `mmr.bags`)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mmr.bags import BagError, open_bag, topics
from mmr.messages import Array, Header, LaserScan
from mmr.ros2 import stamp_seconds

__all__ = ["BagError", "ScanRecord", "iter_scans", "iter_scans_and_labels", "laser_topics", "scan_from_ros",
           "topics"]


@dataclass(frozen=True)
class ScanRecord:
    """One sensor_msgs/LaserScan: perception time (header stamp, seconds) and geometry."""

    t: float
    frame_id: str
    ranges: np.ndarray  # float32, (n,)
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float

    def message(self, seq: int = 0, frame_id: str | None = None) -> LaserScan:
        """The scan as the mmr LaserScan a laser driver publishes (`frame_id` replaces the bag's)."""
        return LaserScan(header=Header(stamp=self.t, frame_id=self.frame_id if frame_id is None else frame_id,
                                       seq=seq),
                         angle_min=self.angle_min, angle_increment=self.angle_increment,
                         range_min=self.range_min, range_max=self.range_max,
                         ranges=Array.from_numpy(self.ranges))


def scan_from_ros(msg: object, bag_time_ns: int | None = None) -> ScanRecord:
    """A ScanRecord from a deserialised sensor_msgs/LaserScan (ROS1 or ROS2 typestore).

    The time is the header stamp; a zero stamp (a driver that does not stamp) falls back to the bag's
    record time when given.
    """
    t = stamp_seconds(msg.header)  # type: ignore[attr-defined]
    if t == 0.0 and bag_time_ns is not None:
        t = bag_time_ns * 1e-9
    return ScanRecord(
        t=t,
        frame_id=str(msg.header.frame_id),  # type: ignore[attr-defined]
        ranges=np.asarray(msg.ranges, dtype=np.float32),  # type: ignore[attr-defined]
        angle_min=float(msg.angle_min),  # type: ignore[attr-defined]
        angle_increment=float(msg.angle_increment),  # type: ignore[attr-defined]
        range_min=float(msg.range_min),  # type: ignore[attr-defined]
        range_max=float(msg.range_max),  # type: ignore[attr-defined]
    )


def laser_topics(path: Path) -> list[str]:
    """The LaserScan topics of a bag."""
    return sorted(t for t, kind in topics(path).items() if kind.endswith("LaserScan"))


def iter_scans(path: Path, topic: str) -> Iterator[ScanRecord]:
    """The LaserScans of `topic`, in bag order. Raises BagError if the topic is absent or not a scan."""
    for kind, record in iter_scans_and_labels(path, topic, label_topic=None):
        if kind == "scan":
            yield record  # type: ignore[misc]


def iter_scans_and_labels(
    path: Path, topic: str, label_topic: str | None = "/leg_cluster_positions"
) -> Iterator[tuple[str, ScanRecord | np.ndarray]]:
    """("scan", ScanRecord) and ("labels", (k, 2) array of x, y) items in bag order.

    leg_tracker's labelled bags write each scan's PoseArray of leg centroids (laser frame) just before
    the scan.
    """
    path = Path(path)
    reader = open_bag(path)
    try:
        by_topic = {c.topic: c for c in reader.connections}
        if topic not in by_topic:
            raise BagError(f"bag {path}: no topic {topic!r} (topics: {sorted(by_topic)})")
        if not by_topic[topic].msgtype.endswith("LaserScan"):
            raise BagError(f"bag {path}: topic {topic!r} is {by_topic[topic].msgtype}, not a LaserScan")
        conns = [by_topic[topic]]
        if label_topic is not None and label_topic in by_topic:
            conns.append(by_topic[label_topic])
        messages = reader.messages(connections=conns)
        while True:
            try:
                item = next(messages, None)
                if item is None:
                    break
                conn, t_ns, raw = item
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as err:  # a damaged chunk or message in the middle: name the bag, stop there
                raise BagError(f"bag {path}: damaged after the messages read so far ({err})") from err
            if conn.topic == topic:
                yield "scan", scan_from_ros(msg, t_ns)
            else:
                yield (
                    "labels",
                    np.array([(p.position.x, p.position.y) for p in msg.poses], dtype=float).reshape(-1, 2),
                )
    finally:
        reader.close()
