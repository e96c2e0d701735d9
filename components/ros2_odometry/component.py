"""The ROS 2 odometry adapter: nav_msgs/msg/Odometry in CDR (what zenoh-bridge-ros2dds publishes for a
ROS 2 robot's /odom) in, mmr Odometry on `<robot>/odom` out, the clock and pose every component uses.

    python -m components.ros2_odometry etc/ros2_odometry.toml

The pose is taken as the robot's in the fixed frame (`[output] frame`); yaw comes from the quaternion,
velocities from the twist. Rejected and counted by reason: `malformed_ros2` (not a CDR Odometry),
`wrong_frame` (a header frame other than `[input] frame_id`), `odom_not_finite`.
"""

from __future__ import annotations

import math
from typing import Annotated

import msgspec

from mmr.component import Component, Rejected
from mmr.config import ComponentConfig, KeyExpr
from mmr.messages import Header, Odometry
from mmr.ros2 import decode_input, stamp_seconds


class InputSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """`[input]`: where the ROS 2 odometry arrives."""

    key: KeyExpr = "odom"
    """Absolute Zenoh key of the ROS 2 topic as zenoh-bridge-ros2dds names it (/odom -> `odom`; with a
    namespace or the bridge's prefix, e.g. `robot1/odom`)."""
    frame_id: str = "odom"
    """The header frame the ROS messages must be in ("" = any): another one is rejected as `wrong_frame`."""


class OutputSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """`[output]`: the mmr odometry published."""

    key: KeyExpr = "odom"
    """Published on `<robot>/<key>`: what the components and the MPI subscribe to."""
    frame: Annotated[str, msgspec.Meta(min_length=1)] = "world"
    """The fixed frame of the poses (the components' and the MPI's `frame`)."""


class Ros2OdometryConfig(ComponentConfig):
    input: InputSection = msgspec.field(default_factory=InputSection)
    output: OutputSection = msgspec.field(default_factory=OutputSection)


def odometry_from_ros(msg: object, frame: str, seq: int = 0) -> Odometry:
    """A deserialised nav_msgs/msg/Odometry as an mmr Odometry in `frame`.

    Raises:
        Rejected: `odom_not_finite` for a NaN or infinite pose, twist or stamp.
    """
    pose, twist = msg.pose.pose, msg.twist.twist  # type: ignore[attr-defined]
    q = pose.orientation
    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    t = stamp_seconds(msg.header)  # type: ignore[attr-defined]
    values = (t, pose.position.x, pose.position.y, yaw, twist.linear.x, twist.linear.y, twist.angular.z)
    if not all(math.isfinite(v) for v in values):
        raise Rejected("odom_not_finite", f"ROS 2 odometry at t={t}: a non-finite value in {values}")
    return Odometry(header=Header(stamp=t, frame_id=frame, seq=seq), x=float(pose.position.x),
                    y=float(pose.position.y), yaw=yaw, vx=float(twist.linear.x), vy=float(twist.linear.y),
                    vyaw=float(twist.angular.z))


class Ros2Odometry(Component[Ros2OdometryConfig]):
    """ROS 2 odometry (CDR, from zenoh-bridge-ros2dds) -> mmr Odometry on <robot>/odom."""

    config_type = Ros2OdometryConfig

    def setup(self) -> None:
        cfg = self.config
        self.out = self.publisher(self.key(cfg.output.key), block=False)  # a state stream: latest wins
        self.subscribe_raw(cfg.input.key, self.on_odometry, queue_size=100, expected=True)
        self._seq = 0

    def on_odometry(self, payload: bytes, key: str) -> None:
        msg = decode_input(payload, "nav_msgs/msg/Odometry")
        want = self.config.input.frame_id
        if want and msg.header.frame_id != want:
            raise Rejected("wrong_frame", f"odometry in frame {msg.header.frame_id!r}, expected {want!r}")
        self._seq += 1
        self.out.put(odometry_from_ros(msg, self.config.output.frame, self._seq))
        self.count("odometry")
