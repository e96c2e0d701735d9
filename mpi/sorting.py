"""f_sort (MPI.md section 3): the order in which the fused set's objects are tried against an input.

A sorter yields *groups* of candidates, highest priority first; within a group the set's order (oldest
first, i.e. by uid). The first-match strategy tries them in sequence; the best-match strategy picks the
closest fusable candidate of the first group that has one. Write a new order as a subclass of `Sorter`.
"""

from __future__ import annotations

import heapq
from abc import ABC, abstractmethod
from collections.abc import Iterator, Sequence

from mpi.index import LabelIndex, _uid
from mpi.objects import UNKNOWN, DetectedObject, FusedObject


class Sorter(ABC):
    """The interface of f_sort."""

    @abstractmethod
    def groups(self, r: DetectedObject, index: LabelIndex) -> Iterator[Sequence[FusedObject]]:
        """Yields the set's objects for input `r` as priority groups, each in set order; every object
        appears exactly once. Groups may be empty. Consumed lazily: later groups may never be asked for."""


class NineSubsetSorter(Sorter):
    """The paper's f_sort (equation 2, read type-major as its text says):

        (tR,iR) (tR,iU) (tR,iO)  (tU,iR) (tU,iU) (tU,iO)  (tO,iR) (tO,iU) (tO,iO)

    where for each of type and id, R = same value as the input's, U = unknown, O = another known value.
    When the input's own value is unknown, class R is empty and unknown-valued objects are in U
    (MPI.md section 3, [decision]).
    """

    def groups(self, r: DetectedObject, index: LabelIndex) -> Iterator[Sequence[FusedObject]]:
        by_type = index.by_type
        rt = r.type
        ri = r.id
        # type classes in order: R, U, O
        type_classes: list[list[dict[str, list[FusedObject]]]] = []
        if rt != UNKNOWN:
            ids = by_type.get(rt)
            type_classes.append([ids] if ids else [])
        else:
            type_classes.append([])
        ids = by_type.get(UNKNOWN)
        type_classes.append([ids] if ids else [])
        if len(by_type) > len(type_classes[0]) + len(type_classes[1]):
            type_classes.append([v for k, v in by_type.items() if k != rt and k != UNKNOWN])
        for tables in type_classes:
            if not tables:
                continue
            if len(tables) == 1:
                ids = tables[0]
                same = ids.get(ri) if ri != UNKNOWN else None
                if same:
                    yield same
                unk = ids.get(UNKNOWN)
                if unk:
                    yield unk
                others = [b for k, b in ids.items() if k != ri and k != UNKNOWN]
            else:
                same_l: list[list[FusedObject]] = []
                unk_l: list[list[FusedObject]] = []
                others = []
                for ids in tables:
                    for k, b in ids.items():
                        if k == UNKNOWN:
                            unk_l.append(b)
                        elif k == ri:
                            same_l.append(b)
                        else:
                            others.append(b)
                if same_l:
                    yield _merged(same_l)
                if unk_l:
                    yield _merged(unk_l)
            if others:
                yield _merged(others)


class SetOrderSorter(Sorter):
    """No priorities: one group, the whole set in its order (a baseline, and for tests)."""

    def groups(self, r: DetectedObject, index: LabelIndex) -> Iterator[Sequence[FusedObject]]:
        yield list(index.by_uid.values())


def _merged(buckets: list[list[FusedObject]]) -> Sequence[FusedObject]:
    if len(buckets) == 1:
        return buckets[0]
    return list(heapq.merge(*buckets, key=_uid))
