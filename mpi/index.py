"""The fused set, indexed by (type, id) label classes so that f_sort does not rebuild its subsets.

The set's order is creation order, which is uid order (uids grow, and an update keeps its uid and place),
so every bucket is a list kept sorted by uid.
"""

from __future__ import annotations

from bisect import bisect_left
from collections.abc import Iterator

from mpi.objects import FusedObject


class LabelIndex:
    """The fused set: ``uid -> object`` in set order, and ``type -> id -> [objects by uid]``."""

    __slots__ = ("by_type", "by_uid")

    def __init__(self) -> None:
        self.by_uid: dict[int, FusedObject] = {}
        self.by_type: dict[str, dict[str, list[FusedObject]]] = {}

    def __len__(self) -> int:
        return len(self.by_uid)

    def __iter__(self) -> Iterator[FusedObject]:
        return iter(self.by_uid.values())

    def bucket(self, type: str, id: str) -> list[FusedObject]:
        ids = self.by_type.get(type)
        if ids is None:
            return []
        return ids.get(id, [])

    def add(self, obj: FusedObject) -> None:
        """Adds a new object; its uid must be larger than every uid in the set."""
        self.by_uid[obj.uid] = obj
        self._insert(obj)

    def replace(self, old: FusedObject, new: FusedObject) -> None:
        """Puts `new` (same uid) in place of `old`, moving it between buckets if its labels changed."""
        self.by_uid[new.uid] = new
        if old.type == new.type and old.id == new.id:
            bucket = self.by_type[old.type][old.id]
            bucket[self._position(bucket, old.uid)] = new
        else:
            self._discard(old)
            self._insert(new)

    def remove(self, obj: FusedObject) -> None:
        del self.by_uid[obj.uid]
        self._discard(obj)

    @staticmethod
    def _position(bucket: list[FusedObject], uid: int) -> int:
        i = bisect_left(bucket, uid, key=_uid)
        if i == len(bucket) or bucket[i].uid != uid:
            raise KeyError(f"uid {uid} is not in its label bucket (index corrupted)")
        return i

    def _insert(self, obj: FusedObject) -> None:
        ids = self.by_type.get(obj.type)
        if ids is None:
            ids = self.by_type[obj.type] = {}
        bucket = ids.get(obj.id)
        if bucket is None:
            ids[obj.id] = [obj]
        elif bucket[-1].uid < obj.uid:
            bucket.append(obj)
        else:
            bucket.insert(bisect_left(bucket, obj.uid, key=_uid), obj)

    def _discard(self, obj: FusedObject) -> None:
        ids = self.by_type[obj.type]
        bucket = ids[obj.id]
        del bucket[self._position(bucket, obj.uid)]
        if not bucket:
            del ids[obj.id]
            if not ids:
                del self.by_type[obj.type]


def _uid(obj: FusedObject) -> int:
    return obj.uid
