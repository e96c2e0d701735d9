"""Fusing two objects (MPI.md section 4): grow the older one's errors, then id, type and pose fusion."""

from __future__ import annotations

from typing import NamedTuple

from mpi.growth import GrowthModel
from mpi.labels import fuse_label
from mpi.objects import DetectedObject, FusedObject, Vec6, make_fused
from mpi.pose import fuse_pose


class Fusion(NamedTuple):
    """A successful fusion of input `r` into `candidate`."""

    candidate: FusedObject
    fused: FusedObject
    distance: float  # normalised distance sum_k (d_k / e_k)^2 over coordinates known in both


class FusionRules:
    """The rules of MPI.md section 4, with the remedies that change them.

    Args:
        growth: the model f_u whose increment is added to the older object's known errors.
        require_position: poses fuse only if some x, y, z is known in both (MPI.md 4.4 [decision]).
        min_pose_err: remedy (MPI.md 5), metres: floor under every known x, y, z error of a fused
            object, so that no fused object becomes a point. 0 = the paper.
        min_angle_err: the same floor for yaw, pitch, roll, radians. 0 = the paper.
        max_distance: remedy, gating: a pair fuses only if its normalised distance is at most this
            (None = no gate, the paper). The boxes test alone accepts a corner of the box; a gate of 1
            accepts only the ellipse inside it.
    """

    __slots__ = ("floor", "growth", "max_distance", "require_position")

    def __init__(self, growth: GrowthModel, require_position: bool = True, min_pose_err: float = 0.0,
                 min_angle_err: float = 0.0, max_distance: float | None = None) -> None:
        self.growth = growth
        self.require_position = require_position
        self.floor: Vec6 | None = None
        if min_pose_err > 0.0 or min_angle_err > 0.0:
            self.floor = (min_pose_err,) * 3 + (min_angle_err,) * 3  # type: ignore[assignment]
        self.max_distance = max_distance

    def apply_floor(self, err: Vec6) -> Vec6:
        f = self.floor
        if f is None:
            return err
        a, b, c, d, e, g = err
        p, q = f[0], f[3]
        return (a if a < 0.0 or a >= p else p, b if b < 0.0 or b >= p else p, c if c < 0.0 or c >= p else p,
                d if d < 0.0 or d >= q else q, e if e < 0.0 or e >= q else q, g if g < 0.0 or g >= q else q)

    def attempt(self, c: FusedObject, r: DetectedObject | FusedObject) -> Fusion | None:
        """Fuses `r` into candidate `c`, or returns None when they cannot fuse.

        The fused object keeps `c`'s uid, takes ``t = max(t1, t2)``, `r`'s source as its last source,
        and the union of both objects' sources.
        """
        ids = fuse_label(c.id, c.c_id, r.id, r.c_id)
        if ids is None:
            return None
        types = fuse_label(c.type, c.c_type, r.type, r.c_type)
        if types is None:
            return None
        dt = r.t - c.t
        e1 = c.pose_err
        e2 = r.pose_err
        if dt > 0.0:
            e1 = _grown(e1, self.growth.increment(c.type, dt))
            t = r.t
        elif dt < 0.0:
            e2 = _grown(e2, self.growth.increment(r.type, -dt))
            t = c.t
        else:
            t = c.t
        res = fuse_pose(c.pose, e1, r.pose, e2, self.require_position)
        if res is None:
            return None
        pose, err, dist = res
        if self.max_distance is not None and dist > self.max_distance:
            return None
        if self.floor is not None:
            err = self.apply_floor(err)
        sources = c.sources
        if type(r) is DetectedObject:
            if r.source and r.source not in sources:
                sources = (*sources, r.source)
        else:
            extra = tuple(s for s in getattr(r, "sources", (r.source,)) if s and s not in sources)
            if extra:
                sources = sources + extra
        fused = make_fused(ids[0], ids[1], types[0], types[1], pose, err, t, r.source or c.source, c.uid,
                           sources)
        return Fusion(c, fused, dist)


def _grown(err: Vec6, inc: Vec6) -> Vec6:
    a, b, c, d, e, f = err
    return (a if a < 0.0 else a + inc[0], b if b < 0.0 else b + inc[1], c if c < 0.0 else c + inc[2],
            d if d < 0.0 else d + inc[3], e if e < 0.0 else e + inc[4], f if f < 0.0 else f + inc[5])
