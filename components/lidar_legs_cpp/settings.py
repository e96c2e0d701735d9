"""The LIDAR component's config (etc/lidar_legs.toml): every table and key, with units and defaults."""

from __future__ import annotations

from typing import Annotated

import msgspec

from mmr.config import ComponentConfig, Finite, KeyExpr, KeySegment, OptionalKeyExpr


class _S(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    pass


class InputSection(_S):
    """`[input]`: where scans and odometry come from."""

    laser_key: OptionalKeyExpr = "sensors/laser/front"
    """Key of mmr LaserScan messages, relative to `<robot>/` ("" = none)."""
    ros2_key: OptionalKeyExpr = ""
    """Absolute key of ROS 2 sensor_msgs/msg/LaserScan in CDR, as zenoh-bridge-ros2dds publishes a topic
    (/scan -> "scan"); "" = none."""
    odom_key: KeyExpr = "odom"
    """Key of mmr Odometry, relative to `<robot>/`: the robot's pose in the fused frame."""
    queue_size: Annotated[int, msgspec.Meta(ge=1)] = 50
    """Scans buffered per input; when full, the newest is dropped and counted (a late scan is useless)."""


class LaserSection(_S):
    """`[laser]`: the sensor and where it sits on the robot."""

    frame_id: str = "laser"
    """Expected header.frame_id of the scans; a scan in another frame is rejected ("" = accept any)."""
    mount: tuple[Finite, Finite, Finite, Finite] = (0.0, 0.0, 0.3, 0.0)
    """Extrinsics: x, y, z (metres) and yaw (radians) of the laser in the robot frame."""


class DetectorSection(_S):
    """`[detector]`: the C++ core's parameters (components/lidar_legs_cpp/include/lidar_legs/*.hpp)."""

    model: str = ""
    """Model file written by `mmr lidar train`; "" = the committed components/lidar_legs_cpp/model."""
    jump_distance: Annotated[float, msgspec.Meta(gt=0.0)] = 0.13
    """Metres between consecutive points that split a segment; the model's training value."""
    min_points: Annotated[int, msgspec.Meta(ge=3)] = 3
    """Smallest segment considered."""
    margin_threshold: Finite | None = None
    """A segment is a leg when the boosted sum exceeds this; absent = the model's calibrated threshold."""
    max_leg_distance: Annotated[float, msgspec.Meta(ge=0.0)] = 8.0
    """Metres; farther legs are ignored (a few points only; the training legs were within 5 m). 0 = all."""
    use_median: bool = False
    """Leg pose from the median of its points instead of the centroid."""
    max_pair_distance: Annotated[float, msgspec.Meta(ge=0.0)] = 0.8
    """Metres: two legs this close are one person."""
    lone_leg_error: Annotated[float, msgspec.Meta(ge=0.0)] = 0.25
    """Metres added (in quadrature) to the error of a person seen by one leg."""
    min_error: Annotated[float, msgspec.Meta(ge=0.0)] = 0.05
    """Metres: floor of each error component."""


class OutputSection(_S):
    """`[output]`: the DetectedObjects published on `<robot>/objects/<generator>`."""

    generator: KeySegment = "lidar"
    frame: str = "world"
    """The fused frame; odometry must be expressed in it."""
    type: str = "person"
    c_type: Annotated[float, msgspec.Meta(ge=0.0, le=1.0)] = 0.18
    """Type confidence of a LIDAR person (the paper's LIDAR: about 0.18)."""
    scale_by_score: bool = True
    """Multiply c_type by the person's classifier score (in (0.5, 1] for a detected leg)."""
    require_odometry: bool = True
    """Without a pose at or before the scan (within odom_max_age), reject the scan; false: a robot
    that never sent odometry stands at the fused frame's origin."""
    odom_max_age: Annotated[float, msgspec.Meta(gt=0.0)] = 0.5
    """Seconds: the latest pose at or before a scan may be this much older than it."""
    publish_empty: bool = False
    """Also publish a DetectedObjects without objects for a scan with no person."""
    surface_offset: Annotated[float, msgspec.Meta(ge=0.0, le=1.0)] = 0.0
    """Metres. Moves each person away from the laser along its bearing: a laser sees the near half of a
    leg, and the centroid of that arc lies about 2r/pi in front of the leg's centre (0.04 m for a leg of
    6 cm radius), so every LIDAR person is biased towards the robot. 0 keeps the centroid (leg_tracker)."""


class LidarLegsConfig(ComponentConfig):
    input: InputSection = msgspec.field(default_factory=InputSection)
    laser: LaserSection = msgspec.field(default_factory=LaserSection)
    detector: DetectorSection = msgspec.field(default_factory=DetectorSection)
    output: OutputSection = msgspec.field(default_factory=OutputSection)
