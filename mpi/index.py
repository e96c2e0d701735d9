"""The fused set, with a uniform grid over (x, y) so that an input is only tried against the objects whose
boxes could reach it (an acceleration structure: it never changes which objects fuse).

An object E can fuse with input R only if ``|x_E - x_R| <= err_E + err_R + growth`` (and the same in y),
where the growth added to the older one is at most `growth_bound` (f_u up to the forgetting horizon; a
larger one would have been forgotten). So the objects farther than ``W = err_R + growth_bound + max_err``
in x or y, with `max_err` the largest x, y error in the set, are skipped. Objects whose x or y is unknown
(error -1) can overlap anything in that axis and are always candidates.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

from mpi.objects import DetectedObject, FusedObject

_floor = math.floor
_Cell = tuple[int, int]


class GridIndex:
    """``uid -> object`` in set order, plus a grid of `cell` metres over (x, y).

    Args:
        cell: metres, the grid's cell size; the best is about the query half-width W (a few metres).
    """

    __slots__ = ("by_uid", "cell", "cell_of", "cells", "max_err", "wide")

    def __init__(self, cell: float) -> None:
        if not cell > 0.0 or not math.isfinite(cell):
            raise ValueError(f"grid cell must be finite and > 0, got {cell!r}")
        self.cell = cell
        self.by_uid: dict[int, FusedObject] = {}
        self.cells: dict[_Cell, dict[int, FusedObject]] = {}
        self.cell_of: dict[int, _Cell | None] = {}
        self.wide: dict[int, FusedObject] = {}  # x or y unknown: always a candidate
        self.max_err = 0.0  # an upper bound of the x, y errors of gridded objects

    def __len__(self) -> int:
        return len(self.by_uid)

    def __iter__(self) -> Iterator[FusedObject]:
        return iter(self.by_uid.values())

    def _key(self, o: FusedObject) -> _Cell | None:
        e = o.pose_err
        ex = e[0]
        ey = e[1]
        if ex < 0.0 or ey < 0.0:
            return None
        if ex > self.max_err:
            self.max_err = ex
        if ey > self.max_err:
            self.max_err = ey
        c = self.cell
        return (_floor(o.pose[0] / c), _floor(o.pose[1] / c))

    def _put(self, o: FusedObject, key: _Cell | None) -> None:
        self.cell_of[o.uid] = key
        if key is None:
            self.wide[o.uid] = o
            return
        members = self.cells.get(key)
        if members is None:
            self.cells[key] = {o.uid: o}
        else:
            members[o.uid] = o

    def _take(self, uid: int) -> None:
        key = self.cell_of.pop(uid)
        if key is None:
            del self.wide[uid]
            return
        members = self.cells[key]
        del members[uid]
        if not members:
            del self.cells[key]

    def add(self, o: FusedObject) -> None:
        """Adds a new object; its uid must be larger than every uid in the set (set order = uid order)."""
        self.by_uid[o.uid] = o
        self._put(o, self._key(o))

    def replace(self, old: FusedObject, new: FusedObject) -> None:
        """Puts `new` (same uid) in place of `old`; the set order is kept."""
        uid = new.uid
        self.by_uid[uid] = new
        key = self._key(new)
        if key is not None and key == self.cell_of[uid]:
            self.cells[key][uid] = new
        else:
            self._take(uid)
            self._put(new, key)

    def remove(self, o: FusedObject) -> None:
        del self.by_uid[o.uid]
        self._take(o.uid)

    def refresh_bound(self) -> None:
        """Recomputes `max_err` exactly (after removals it may only be too large, which is safe)."""
        m = 0.0
        for o in self.by_uid.values():
            ex, ey = o.pose_err[0], o.pose_err[1]
            if ex >= 0.0 and ey >= 0.0:
                m = max(m, ex, ey)
        self.max_err = m

    def candidates(self, r: DetectedObject, growth_bound: float) -> list[FusedObject]:
        """The set's objects that could fuse with `r`, a superset of those that can (any order)."""
        e = r.pose_err
        ex = e[0]
        ey = e[1]
        if ex < 0.0 or ey < 0.0 or len(self.by_uid) <= 8:
            return list(self.by_uid.values())
        x = r.pose[0]
        y = r.pose[1]
        # per object: |x_E - x_R| <= err_E + rx with rx = err_R + growth_bound (+ a rounding margin so as
        # to stay a superset), the same in y; cells: within w = max(rx, ry) + max_err
        margin = 1e-9 * (1.0 + abs(x) + abs(y) + ex + ey + growth_bound + self.max_err)
        rx = ex + growth_bound + margin
        ry = ey + growth_bound + margin
        w = (rx if rx > ry else ry) + self.max_err
        if not math.isfinite(w):
            return list(self.by_uid.values())
        c = self.cell
        x0 = _floor((x - w) / c)
        x1 = _floor((x + w) / c)
        y0 = _floor((y - w) / c)
        y1 = _floor((y + w) / c)
        out = list(self.wide.values()) if self.wide else []
        append = out.append
        cells = self.cells
        if (x1 - x0 + 1) * (y1 - y0 + 1) > len(cells):
            groups = [m for (i, j), m in cells.items() if x0 <= i <= x1 and y0 <= j <= y1]
        else:
            get = cells.get
            groups = []
            for i in range(x0, x1 + 1):
                for j in range(y0, y1 + 1):
                    members = get((i, j))
                    if members:
                        groups.append(members)
        for members in groups:
            for o in members.values():
                p = o.pose
                e = o.pose_err
                dx = p[0] - x
                dy = p[1] - y
                if -e[0] - rx <= dx <= e[0] + rx and -e[1] - ry <= dy <= e[1] + ry:
                    append(o)
        return out
