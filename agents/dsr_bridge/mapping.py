"""How the MPI's fused objects become DSR nodes: node type and name, attributes, RT pose.

A fused object of type `chair` becomes a node of type `chair` (one of the configured `node_types`;
any other type becomes `object`) named `<node type>_<uid>`, with an RT edge from the root node whose
`rt_translation` is the pose in mm and `rt_rotation_euler_xyz` is (roll, pitch, yaw), and attributes:

    obj_uid (uint64)  obj_id (string)  obj_type (string)  obj_c_id (float)  obj_c_type (float)
    obj_pose_err (float vector: ex, ey, ez metres, eyaw, epitch, eroll radians)
    obj_timestamp (double, perception time, s)  obj_sources (string, comma-separated generators)
"""

from __future__ import annotations

import math

from mmr.config import LARGEST
from mmr.dsr.graph import Typed
from mmr.dsr.types import AttrType
from mmr.messages import FusedObjectMsg


class InvalidObject(ValueError):
    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason, self.detail = reason, detail


def check(obj: FusedObjectMsg) -> None:
    """Raises InvalidObject naming the field when a fused object cannot be written to the graph."""
    for name in ("c_id", "c_type"):
        c = getattr(obj, name)
        if not 0.0 <= c <= 1.0:  # also NaN
            raise InvalidObject(f"invalid {name}", f"object uid {obj.uid}: {name} {c} is not in [0, 1]")
    for name in ("pose", "pose_err"):
        if not all(math.isfinite(v) for v in getattr(obj, name)):
            raise InvalidObject(f"invalid {name}", f"object uid {obj.uid}: {name} {getattr(obj, name)} "
                                "is not finite")
    # checked before anything is written: the RT edge holds the position in mm, where 1e306 m is inf
    if max(abs(v) for v in obj.pose[:3]) > LARGEST:
        raise InvalidObject("invalid pose", f"object uid {obj.uid}: position {obj.pose[:3]} lies beyond "
                            f"+-{LARGEST:g} m")
    if not math.isfinite(obj.t):
        raise InvalidObject("invalid t", f"object uid {obj.uid}: t {obj.t} is not finite")
    if obj.uid < 0 or obj.uid >= 2**64:
        raise InvalidObject("invalid uid", f"uid {obj.uid} is not a uint64")


def node_type(obj_type: str, node_types: list[str], fallback: str) -> str:
    t = obj_type.strip().lower()
    return t if t in node_types else fallback


def attributes(obj: FusedObjectMsg) -> dict[str, object]:
    return {
        "obj_uid": Typed(AttrType.UINT64, obj.uid),
        "obj_id": obj.id,
        "obj_type": obj.type,
        "obj_c_id": Typed(AttrType.FLOAT, float(obj.c_id)),
        "obj_c_type": Typed(AttrType.FLOAT, float(obj.c_type)),
        "obj_pose_err": Typed(AttrType.FLOAT_VECTOR, [float(v) for v in obj.pose_err]),
        "obj_timestamp": Typed(AttrType.DOUBLE, float(obj.t)),
        "obj_sources": ",".join(obj.sources or ([obj.source] if obj.source else [])),
    }


def rt_of(obj: FusedObjectMsg) -> tuple[list[float], list[float]]:
    """(translation mm, euler xyz rad) of a pose (x, y, z, yaw, pitch, roll)."""
    x, y, z, yaw, pitch, roll = obj.pose
    return [x * 1000.0, y * 1000.0, z * 1000.0], [roll, pitch, yaw]
