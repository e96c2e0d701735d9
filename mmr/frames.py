"""Planar poses and the transform between frames: what every generator needs to put a measurement of
its sensor's frame into the fixed frame (REP-103: x forward, y left, yaw counter-clockwise). No
transport here, so pure models (the RFID reader's, the simulator's) can use it."""

from __future__ import annotations

import math
from typing import Any

Pose2 = tuple[float, float, float]  # x, y, yaw in the fixed frame


def to_fixed_frame(pose: Pose2, x: Any, y: Any) -> tuple[Any, Any]:
    """A point (x, y) of the frame at `pose` (a robot, or a sensor on it) in the frame `pose` is given
    in: rotated by its yaw, then moved to its origin. `x` and `y` may be floats or numpy arrays."""
    px, py, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    return px + c * x - s * y, py + s * x + c * y
