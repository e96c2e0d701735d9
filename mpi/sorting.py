"""f_sort (MPI.md section 3): the order in which the fused set's objects are tried against an input.

A sorter gives each object a priority class for input R (smaller first); within a class the set's order
holds (oldest first, i.e. by uid). The integrator asks for the classes of the objects that could reach R
(see `mpi.index`); leaving out objects that cannot fuse does not change which one fuses, since the order
of the others is unchanged. The set's uids are unique, so (priority, uid) orders objects totally. The
first-match strategy tries the classes in sequence; the best-match one picks the closest fusable
candidate of the first class that has one. Write a new order as a subclass of `Sorter`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

from mpi.objects import UNKNOWN, DetectedObject, FusedObject


class Sorter(ABC):
    """The interface of f_sort."""

    @abstractmethod
    def priority(self, obj: FusedObject, r: DetectedObject) -> int:
        """The class of `obj` for input `r`; smaller classes are tried first. Must depend only on
        `obj` and `r`."""

    def groups(self, r: DetectedObject, objects: Sequence[FusedObject]) -> list[Sequence[FusedObject]]:
        """`objects` as priority classes, in class order, each in set order (by uid)."""
        if len(objects) <= 1:
            return [objects] if objects else []
        prio = self.priority
        return _runs(sorted([(prio(o, r), o.uid, o) for o in objects]))


def _runs(keyed: list[tuple[int, int, FusedObject]]) -> list[Sequence[FusedObject]]:
    """Splits (priority, uid, object) triples, sorted, into the lists of equal priority."""
    out: list[Sequence[FusedObject]] = []
    current = keyed[0][0]
    group: list[FusedObject] = []
    for p, _, o in keyed:
        if p != current:
            out.append(group)
            group = []
            current = p
        group.append(o)
    out.append(group)
    return out


class NineSubsetSorter(Sorter):
    """The paper's f_sort (equation 2, read type-major as its text says):

        (tR,iR) (tR,iU) (tR,iO)  (tU,iR) (tU,iU) (tU,iO)  (tO,iR) (tO,iU) (tO,iO)   -> classes 0..8

    where for each of type and id, R = same value as the input's, U = unknown, O = another known value.
    When the input's own value is unknown, class R is empty and unknown-valued objects are in U
    (MPI.md section 3, [decision]).
    """

    def groups(self, r: DetectedObject, objects: Sequence[FusedObject]) -> list[Sequence[FusedObject]]:
        if len(objects) <= 1:
            return [objects] if objects else []
        rt = r.type
        ri = r.id
        keyed = []
        for o in objects:  # the priority below, inlined: this runs for every input
            t = o.type
            i = o.id
            p = 3 if t == UNKNOWN else 0 if t == rt else 6
            p += 1 if i == UNKNOWN else 0 if i == ri else 2
            keyed.append((p, o.uid, o))
        keyed.sort()
        return _runs(keyed)

    def priority(self, obj: FusedObject, r: DetectedObject) -> int:
        t = obj.type
        if t == UNKNOWN:
            p = 3
        elif t == r.type:
            p = 0
        else:
            p = 6
        i = obj.id
        if i == UNKNOWN:
            return p + 1
        if i == r.id:
            return p
        return p + 2


class SetOrderSorter(Sorter):
    """No priorities: one class, the whole set in its order (a baseline, and for tests)."""

    def priority(self, obj: FusedObject, r: DetectedObject) -> int:
        return 0
