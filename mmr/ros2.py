"""ROS 2 messages in CDR, as zenoh-bridge-ros2dds publishes them on Zenoh, without a ROS install (PyPI
`rosbags`' typestore). The adapters that turn them into mmr messages (the LIDAR's LaserScan input, the
odometry adapter) decode through here."""

from __future__ import annotations

import functools
from typing import Any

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


def encode_cdr(message: Any, msgtype: str) -> bytes:
    """A message object of `typestore().types[msgtype]` as the CDR a ROS 2 publisher sends."""
    return bytes(typestore().serialize_cdr(message, msgtype))


def stamp_seconds(header: Any) -> float:
    """A std_msgs/Header's stamp in seconds (ROS 1 and ROS 2 stamps have the same fields in rosbags)."""
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)
