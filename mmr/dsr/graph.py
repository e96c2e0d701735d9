"""One replica of the DSR graph: nodes, edges, typed attributes, as a state-based CRDT.

The replica is a set of last-writer-wins registers, one per node (existence, name, type), per node
attribute, per edge and per edge attribute, each stamped `(t, agent_id)` (see `ids.Clock`). Applying an
op keeps the register with the greater stamp, so replicas that have seen the same ops hold the same
state whatever the order, duplication or delay of the ops (see `ops.py` for the ops). Rules:

- node ids are never reused, so a node tombstone is final: it removes the node's attributes and every
  edge that touches it, and later ops for that id are ignored (remove wins);
- tombstones are kept until `compact_tombstones(horizon)` drops those older than the horizon (the
  replicator does it every digest period with `tombstone_horizon`); the replica remembers the ids it
  compacted (an int each, not the registers) and ignores any later op for them, so a delayed copy of a
  compacted node cannot bring it back, while an old node it never held still arrives by anti-entropy.
  A replica cut off for longer than the horizon must rejoin from a peer's snapshot;
- an edge may be deleted and inserted again: an edge's attributes older than its latest insert or delete
  are dropped;
- ops for a node this replica has not seen yet (an attribute, an edge) are kept, invisible, until the
  node arrives (`pending`); `expire_pending` rejects the ones whose node never came;
- names are unique: when two agents give two nodes the same name concurrently, the lower id keeps it
  and the other shows as `<type>_<hex id>`, as DSR names nodes without a usable name.

Local writes (`insert_node`, `update_node_attrs`, `insert_or_assign_edge`, `delete_node`, ...) go through
the same `apply` as remote ops and are queued in an outbox that the replicator sends. Every applied
change fires signals after the replica's lock is released. A 256-bucket digest (XOR of register hashes)
is recomputed, for the buckets that changed, when it is asked for.
"""

from __future__ import annotations

import gc
import hashlib
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from mmr.dsr.ids import MAX_STAMP, Clock, IdGenerator, check_agent_id
from mmr.dsr.ops import EdgeAttrOp, EdgeOp, NodeAttrOp, NodeOp, Op
from mmr.dsr.types import _CHECKS, _WHAT, KNOWN_ATTRS, AttrTypeError, check_attr, infer

N_BUCKETS = 256
RT = "RT"
ROOT_TYPES = ("root", "world")  # older DSR files call the root type `world`

EdgeKey = tuple[int, int, str]


class DsrError(ValueError):
    """A local write the graph refuses (missing node, taken name, wrong attribute type...)."""


class Rejection(NamedTuple):
    op: Op
    reason: str


@dataclass(frozen=True)
class Attr:
    value: Any
    code: int
    t: int  # stamp time, ns
    agent_id: int  # the agent that wrote it


@dataclass
class Node:
    id: int
    name: str
    type: str
    agent_id: int
    attrs: dict[str, Attr] = field(default_factory=dict)

    def get(self, name: str, default: Any = None) -> Any:
        a = self.attrs.get(name)
        return default if a is None else a.value


@dataclass
class Edge:
    src: int
    dst: int
    type: str
    attrs: dict[str, Attr] = field(default_factory=dict)

    def get(self, name: str, default: Any = None) -> Any:
        a = self.attrs.get(name)
        return default if a is None else a.value


class Signal:
    """A list of callbacks; `emit` calls each, and an exception in one is counted, not propagated."""

    def __init__(self, name: str) -> None:
        self.name = name
        self._slots: list[Callable[..., Any]] = []
        self.errors = 0

    def connect(self, fn: Callable[..., Any]) -> None:
        self._slots.append(fn)

    def disconnect(self, fn: Callable[..., Any]) -> None:
        self._slots.remove(fn)

    def emit(self, *args: Any) -> None:
        for fn in list(self._slots):
            try:
                fn(*args)
            except Exception:  # a broken listener must not break replication
                self.errors += 1


_STR_HASH: dict[str, int] = {}


def _sh(s: str) -> int:
    """A process-independent 64-bit hash of a string (Python's own str hash is salted per process)."""
    h = _STR_HASH.get(s)
    if h is None:
        if len(_STR_HASH) > 100_000:
            _STR_HASH.clear()
        h = _STR_HASH[s] = int.from_bytes(hashlib.blake2b(s.encode(), digest_size=8).digest(), "little")
    return h


def _h(key: tuple[Any, ...], t: int, a: int, flag: Any) -> int:
    """The digest hash of one register state. Ints hash alike in every CPython process (only str and
    bytes hashes are salted), so the key's strings are replaced by their blake2b hashes and the tuple is
    hashed by CPython's tuple hash (unchanged since 3.8)."""
    k = key[0]
    if k == "na":
        parts: tuple[int, ...] = (1, key[1], _sh(key[2]))
    elif k == "n":
        parts = (0, key[1])
    elif k == "e":
        parts = (2, key[1], key[2], _sh(key[3]))
    else:
        parts = (3, key[1], key[2], _sh(key[3]), _sh(key[4]))
    return hash((parts, t, a, flag)) & 0xFFFFFFFFFFFFFFFF


def bucket_of(node_id: int) -> int:
    return ((node_id * 0x9E3779B97F4A7C15) & 0xFFFFFFFFFFFFFFFF) >> 56


class Graph:
    """A DSR graph replica. `agent_id` (0-4095) stamps this replica's writes and mints its node ids."""

    def __init__(self, agent_id: int, name: str = "dsr") -> None:
        self.agent_id = check_agent_id(agent_id)
        self.name = name
        self.clock = Clock()
        self.ids = IdGenerator(agent_id)
        self.lock = threading.RLock()
        self._nodes: dict[int, list[Any]] = {}  # id -> [t, a, name, type, creator]
        self._dead: dict[int, tuple[int, int]] = {}  # id -> tombstone stamp
        self._compacted_ids: set[int] = set()  # nodes whose tombstones were dropped (ids are never reused)
        self._oldest_dead: float = float("inf")  # ns, at most the oldest tombstone's stamp
        self.compacted = 0  # tombstones dropped so far
        self.stale_ignored = 0  # node ops for compacted nodes, ignored
        self._nattrs: dict[int, dict[str, tuple[int, int, int, Any, bool]]] = {}
        self._edges: dict[EdgeKey, list[Any]] = {}  # key -> [t, a, alive]
        self._eattrs: dict[EdgeKey, dict[str, tuple[int, int, int, Any, bool]]] = {}
        self._adj: dict[int, set[EdgeKey]] = {}
        self._names: dict[str, set[int]] = {}
        self._pending: dict[tuple[Any, ...], tuple[float, Op]] = {}
        self.buckets = [0] * N_BUCKETS
        # digest buckets hold node ids: a node's registers (its own, its attributes, the edges into it
        # and their attributes) are in the bucket of its id
        self._bucket_nodes: list[set[int]] = [set() for _ in range(N_BUCKETS)]
        self._dirty_buckets: set[int] = set()
        self._outbox: list[Op] = []
        self.rt_version = 0
        self.version = 0  # bumped on every applied change
        self.rejected: dict[str, int] = {}
        self.observers: list[Callable[[tuple[Any, ...], Op | None], None]] = []  # register -> op / dropped
        self.node_updated = Signal("node_updated")  # (id, type)
        self.node_attrs_updated = Signal("node_attrs_updated")  # (id, [names])
        self.node_deleted = Signal("node_deleted")  # (id, type)
        self.edge_updated = Signal("edge_updated")  # (src, dst, type)
        self.edge_attrs_updated = Signal("edge_attrs_updated")  # (src, dst, type, [names])
        self.edge_deleted = Signal("edge_deleted")  # (src, dst, type)
        self.node_attr_deleted = Signal("node_attr_deleted")  # (id, name)
        self.edge_attr_deleted = Signal("edge_attr_deleted")  # (src, dst, type, name)
        self._events: list[tuple[Signal, tuple[Any, ...]]] = []
        self._attr_events: dict[int, list[str]] = {}

    # ---- digest bookkeeping ----------------------------------------------------------------------

    def _set_reg(self, key: tuple[Any, ...], bucket: int, op: Op | None) -> None:
        """Notes that register `key` changed (op) or went away (None): its bucket's digest is stale."""
        if op is not None:
            self._bucket_nodes[bucket].add(key[1] if key[0] in ("n", "na") else key[2])
        self._dirty_buckets.add(bucket)
        for obs in self.observers:
            obs(key, op)

    def _node_ops(self, nid: int) -> Iterator[Op]:
        """Every register of node `nid`'s digest share, as ops: the node (or its tombstone), its attributes,
        the edges into it and their attributes (pending ones included)."""
        dead = self._dead.get(nid)
        if dead is not None:
            yield NodeOp(nid, dead[0], dead[1], False, "", "", 0)
        cur = self._nodes.get(nid)
        if cur is not None:
            yield NodeOp(nid, cur[0], cur[1], True, cur[2], cur[3], cur[4])
        for name, r in self._nattrs.get(nid, {}).items():
            yield NodeAttrOp(nid, name, r[0], r[1], r[2], r[3], r[4])
        for k in self._adj.get(nid, ()):
            if k[1] != nid:
                continue
            e = self._edges.get(k)
            if e is not None:
                yield EdgeOp(k[0], k[1], k[2], e[0], e[1], e[2])
            for name, r in self._eattrs.get(k, {}).items():
                yield EdgeAttrOp(k[0], k[1], k[2], name, r[0], r[1], r[2], r[3], r[4])

    @staticmethod
    def _op_hash(op: Op) -> int:
        if type(op) is NodeAttrOp:
            return _h(("na", op.id, op.name), op.t, op.a, op.present)
        if type(op) is NodeOp:
            return _h(("n", op.id), op.t, op.a, op.alive)
        if type(op) is EdgeOp:
            return _h(("e", op.src, op.dst, op.type), op.t, op.a, op.alive)
        return _h(("ea", op.src, op.dst, op.type, op.name), op.t, op.a, op.present)  # type: ignore[union-attr]

    def _refresh_digest(self) -> None:
        """Recomputes the digest of the buckets changed since the last call (the digest is lazy: hashing
        every register on every change would cost more than the change itself)."""
        for b in self._dirty_buckets:
            acc = 0
            for nid in self._bucket_nodes[b]:
                for op in self._node_ops(nid):
                    acc ^= self._op_hash(op)
            self.buckets[b] = acc
        self._dirty_buckets.clear()

    # ---- applying ops ------------------------------------------------------------------------------

    def apply(self, ops: Iterable[Op], *, now: float | None = None) -> list[Rejection]:
        """Applies remote ops (any order, duplicates fine); returns the rejected ones with reasons."""
        rejected: list[Rejection] = []
        now = time.monotonic() if now is None else now
        ops = ops if isinstance(ops, list) else list(ops)
        # a big batch (a join, a restore) allocates many small containers; Python's cyclic collector
        # would rescan the whole heap several times meanwhile (3x the cost): pause it
        pause = len(ops) > 2000 and gc.isenabled()
        if pause:
            gc.disable()
        try:
            with self.lock:
                for op in self._apply_fresh_attrs(ops):
                    reason = self._apply(op, now)
                    if reason is not None:
                        rejected.append(Rejection(op, reason))
                        kind = reason.split(":", 1)[0]
                        self.rejected[kind] = self.rejected.get(kind, 0) + 1
                events, self._events = self._events, []
                self._attr_events = {}
        finally:
            if pause:
                gc.enable()
        self._emit(events)
        return rejected

    def _apply_fresh_attrs(self, ops: list[Op]) -> Iterator[Op]:
        """The hot path of `apply`, inlined: a valid attribute of a known node that is newer than the
        register it replaces (most ops of a join, and of a stream of updates) is applied here; every
        other op is yielded for `_apply` (which also names what is wrong with a bad one). The result is
        what `_apply` would do for each op, in the same order."""
        nodes, nattrs, dirty = self._nodes, self._nattrs, self._dirty_buckets
        observers, attr_events, events = self.observers, self._attr_events, self._events
        checks, what, known, sig = _CHECKS, _WHAT, KNOWN_ATTRS, self.node_attrs_updated
        max_t = self.clock._last
        applied = 0
        try:
            for op in ops:
                if type(op) is not NodeAttrOp or not op.present:
                    yield op
                    continue
                nid, name, code, t, a = op.id, op.name, op.code, op.t, op.a
                check = checks.get(code) if type(code) is int else None
                if (check is None or nid not in nodes or type(name) is not str or not name
                        or type(t) is not int or type(a) is not int or not 0 <= t < MAX_STAMP
                        or not 0 <= a <= 4095):
                    yield op
                    continue
                allowed = known.get(name)
                if allowed is not None and code not in allowed:
                    yield op  # _apply names the fault
                    continue
                try:  # checked before the stamp, as _apply does: a bad op is rejected even if old
                    value = check(op.value, what[code])
                except AttrTypeError:
                    yield op
                    continue
                attrs = nattrs.get(nid)
                if attrs is None:
                    attrs = nattrs[nid] = {}
                cur = attrs.get(name)
                if cur is not None and (cur[0], cur[1]) >= (t, a):
                    continue  # an older or the same write: nothing to do
                if allowed is not None and (name == "parent" or name == "level"):
                    self.rt_version += 1
                if value is not op.value:
                    op = NodeAttrOp(nid, name, t, a, code, value, True)
                attrs[name] = (t, a, code, value, True)
                dirty.add(((nid * 0x9E3779B97F4A7C15) & 0xFFFFFFFFFFFFFFFF) >> 56)  # the node is in it
                if observers:
                    key = ("na", nid, name)
                    for obs in observers:
                        obs(key, op)
                if t > max_t:
                    max_t = t
                applied += 1
                names = attr_events.get(nid)
                if names is None:
                    names = attr_events[nid] = []
                    events.append((sig, (nid, names)))
                names.append(name)
        finally:
            self.version += applied
            self.clock.observe(max_t)

    def _emit(self, events: list[tuple[Signal, tuple[Any, ...]]]) -> None:
        for sig, args in events:
            if sig._slots:
                sig.emit(*args)

    def _apply(self, op: Op, now: float) -> str | None:
        t, a = op.t, op.a
        if type(t) is not int or type(a) is not int or not 0 <= t < MAX_STAMP or not 0 <= a <= 4095:
            return f"bad stamp: ({t!r}, {a!r})"
        if t > self.clock._last:
            self.clock.observe(t)
        kind = type(op)
        if kind is NodeAttrOp:
            return self._apply_nattr(op, now)  # type: ignore[arg-type]
        if kind is NodeOp:
            return self._apply_node(op)  # type: ignore[arg-type]
        if kind is EdgeAttrOp:
            return self._apply_eattr(op, now)  # type: ignore[arg-type]
        if kind is EdgeOp:
            return self._apply_edge(op, now)  # type: ignore[arg-type]
        return f"unknown op: {kind.__name__}"

    def _note_attr(self, nid: int, name: str) -> None:
        """Queues node_attrs_updated, one signal per node and batch listing every attribute changed."""
        names = self._attr_events.get(nid)
        if names is None:
            names = self._attr_events[nid] = []
            self._events.append((self.node_attrs_updated, (nid, names)))
        names.append(name)

    def _apply_node(self, op: NodeOp) -> str | None:
        nid = op.id
        if type(nid) is not int or not 0 <= nid < 1 << 64:
            return f"bad node: id {nid!r} is not a uint64"
        dead = self._dead.get(nid)
        if dead is None and nid in self._compacted_ids:
            # deleted here and its tombstone compacted: a late copy, not an error
            self.stale_ignored += 1
            return None
        if dead is not None:
            if not op.alive and (op.t, op.a) > dead:
                self._dead[nid] = (op.t, op.a)
                self._set_reg(("n", nid), bucket_of(nid), op)
                self.version += 1
            return None
        if not op.alive:
            self._tombstone(op)
            return None
        if not isinstance(op.type, str) or not op.type:
            return f"bad node: node {nid} has no type"
        if not isinstance(op.name, str):
            return f"bad node: node {nid} has a name that is not a string"
        cur = self._nodes.get(nid)
        if cur is not None and (cur[0], cur[1]) >= (op.t, op.a):
            return None
        if cur is not None:
            self._names.get(cur[2], set()).discard(nid)
        self._nodes[nid] = [op.t, op.a, op.name, op.type, op.creator]
        if op.name:
            self._names.setdefault(op.name, set()).add(nid)
        self._set_reg(("n", nid), bucket_of(nid), op)
        self.ids.observe(nid)
        self.version += 1
        self._events.append((self.node_updated, (nid, op.type)))
        if cur is None:
            attrs = self._nattrs.get(nid)
            if attrs:
                for name, r in attrs.items():
                    self._pending.pop(("na", nid, name), None)
                    if r[4]:
                        self._note_attr(nid, name)
            for k in self._adj.get(nid, ()):
                if k[0] not in self._nodes or k[1] not in self._nodes:
                    continue  # still waiting for its other end
                self._pending.pop(("e", *k), None)
                e = self._edges.get(k)
                if e is not None and e[2]:
                    if k[2] == RT:
                        self.rt_version += 1
                    self._events.append((self.edge_updated, k))
        return None

    def _tombstone(self, op: NodeOp) -> None:
        nid = op.id
        b = bucket_of(nid)
        cur = self._nodes.get(nid)
        for k in list(self._adj.get(nid, ())):
            self._drop_edge(k, visible=cur is not None)
        self._adj.pop(nid, None)
        self._nodes.pop(nid, None)
        if cur is not None:
            ids = self._names.get(cur[2])
            if ids is not None:
                ids.discard(nid)
                if not ids:
                    del self._names[cur[2]]
        for name in self._nattrs.pop(nid, {}):
            self._pending.pop(("na", nid, name), None)
            self._set_reg(("na", nid, name), b, None)
        self._dead[nid] = (op.t, op.a)
        if op.t < self._oldest_dead:
            self._oldest_dead = op.t
        self._set_reg(("n", nid), b, op)
        self.rt_version += 1
        self.version += 1
        if cur is not None:
            self._events.append((self.node_deleted, (nid, cur[3])))

    def _link(self, k: EdgeKey) -> None:
        adj = self._adj
        for end in (k[0], k[1]):
            s = adj.get(end)
            if s is None:
                adj[end] = {k}
            else:
                s.add(k)

    def _drop_edge(self, k: EdgeKey, visible: bool) -> None:
        b = bucket_of(k[1])
        e = self._edges.pop(k, None)
        for name in self._eattrs.pop(k, {}):
            self._set_reg(("ea", *k, name), b, None)
        self._pending.pop(("e", *k), None)
        if e is not None:
            self._set_reg(("e", *k), b, None)
            if visible and e[2] and k[0] in self._nodes and k[1] in self._nodes:
                self._events.append((self.edge_deleted, k))
        for end in (k[0], k[1]):
            s = self._adj.get(end)
            if s is not None:
                s.discard(k)

    def _gone(self, nid: int) -> bool:
        """Whether node `nid` was deleted here: its tombstone supersedes every op of it and of its
        edges. Once the tombstone is compacted only the id is left, and a late op of it would wait in
        `pending` for a node that never comes back (ids are not reused), so it is dropped as stale."""
        if nid in self._dead:
            return True
        if nid in self._compacted_ids:
            self.stale_ignored += 1
            return True
        return False

    def _apply_nattr(self, op: NodeAttrOp, now: float) -> str | None:
        """A node attribute op that `_apply_fresh_attrs` passed on: a bad one, a deletion, an attribute
        of a node not held (yet), or one with a type code that is not a plain int."""
        nid = op.id
        if self._gone(nid):
            return None
        name = op.name
        if op.present:
            try:
                value = check_attr(name, op.code, op.value)
            except AttrTypeError as err:
                return f"bad attribute: node {nid}: {err}"
            if value is not op.value:
                op = NodeAttrOp(nid, name, op.t, op.a, op.code, value, True)
        elif not isinstance(name, str) or not name:
            return f"bad attribute: node {nid}: attribute name {name!r} is not a non-empty string"
        attrs = self._nattrs.get(nid)
        if attrs is None:
            attrs = self._nattrs[nid] = {}
        cur = attrs.get(name)
        if cur is not None and (cur[0], cur[1]) >= (op.t, op.a):
            return None
        attrs[name] = (op.t, op.a, op.code, op.value, op.present)
        key = ("na", nid, name)
        self._set_reg(key, bucket_of(nid), op)
        self.version += 1
        if nid in self._nodes:
            if name == "parent" or name == "level":
                self.rt_version += 1
            if op.present:
                self._note_attr(nid, name)
            else:
                self._events.append((self.node_attr_deleted, (nid, name)))
        else:
            self._pending[key] = (now, op)
        return None

    def _apply_edge(self, op: EdgeOp, now: float) -> str | None:
        if self._gone(op.src) or self._gone(op.dst):
            return None  # superseded: the node's tombstone removed its edges
        if not isinstance(op.type, str) or not op.type:
            return f"bad edge: edge {op.src}->{op.dst} has no type"
        k = (op.src, op.dst, op.type)
        cur = self._edges.get(k)
        if cur is not None and (cur[0], cur[1]) >= (op.t, op.a):
            return None
        b = bucket_of(op.dst)
        attrs = self._eattrs.get(k)
        if attrs:
            for name in [n for n, r in attrs.items() if (r[0], r[1]) < (op.t, op.a)]:
                del attrs[name]
                self._set_reg(("ea", *k, name), b, None)
        self._edges[k] = [op.t, op.a, op.alive]
        self._set_reg(("e", *k), b, op)
        self._link(k)
        self.version += 1
        visible = op.src in self._nodes and op.dst in self._nodes
        if not visible:
            self._pending[("e", *k)] = (now, op)
            return None
        if op.type == RT:
            self.rt_version += 1
        was_alive = cur is not None and cur[2]
        if op.alive:
            self._events.append((self.edge_updated, k))
        elif was_alive:
            self._events.append((self.edge_deleted, k))
        return None

    def _apply_eattr(self, op: EdgeAttrOp, now: float) -> str | None:
        if self._gone(op.src) or self._gone(op.dst):
            return None
        if op.present:
            try:
                value = check_attr(op.name, op.code, op.value)
            except AttrTypeError as err:
                return f"bad attribute: edge {op.src}->{op.dst} {op.type}: {err}"
            if value is not op.value:
                op = EdgeAttrOp(op.src, op.dst, op.type, op.name, op.t, op.a, op.code, value, True)
        k = (op.src, op.dst, op.type)
        e = self._edges.get(k)
        if e is not None and (op.t, op.a) < (e[0], e[1]):
            return None
        attrs = self._eattrs.get(k)
        if attrs is None:
            attrs = self._eattrs[k] = {}
        cur = attrs.get(op.name)
        if cur is not None and (cur[0], cur[1]) >= (op.t, op.a):
            return None
        attrs[op.name] = (op.t, op.a, op.code, op.value, op.present)
        self._set_reg(("ea", *k, op.name), bucket_of(op.dst), op)
        self.version += 1
        self._link(k)
        if e is not None and e[2] and op.src in self._nodes and op.dst in self._nodes:
            if op.type == RT:
                self.rt_version += 1
            if op.present:
                self._events.append((self.edge_attrs_updated, (*k, [op.name])))
            else:
                self._events.append((self.edge_attr_deleted, (*k, op.name)))
        return None

    def expire_pending(self, max_age: float, *, now: float | None = None) -> list[Rejection]:
        """Rejects buffered ops whose node has not arrived within `max_age` seconds, and drops them."""
        now = time.monotonic() if now is None else now
        out: list[Rejection] = []
        with self.lock:
            for key, (since, op) in list(self._pending.items()):
                if now - since < max_age:
                    continue
                del self._pending[key]
                self.version += 1
                if isinstance(op, NodeAttrOp):
                    attrs = self._nattrs.get(op.id, {})
                    if op.id not in self._nodes and attrs.pop(op.name, None) is not None:
                        self._set_reg(key, bucket_of(op.id), None)
                    if not attrs:
                        self._nattrs.pop(op.id, None)
                    reason = f"attribute of missing node: {op.name!r} of node {op.id} (waited {max_age:g} s)"
                else:
                    k = (op.src, op.dst, op.type)
                    missing = op.dst if op.src in self._nodes else op.src
                    self._drop_edge(k, visible=False)
                    reason = (f"edge to missing node: {op.type} edge {op.src}->{op.dst}: node {missing} "
                              f"not seen (waited {max_age:g} s)")
                out.append(Rejection(op, reason))
                kind = reason.split(":", 1)[0]
                self.rejected[kind] = self.rejected.get(kind, 0) + 1
        return out

    @property
    def pending(self) -> int:
        return len(self._pending)

    # ---- local writes -------------------------------------------------------------------------------

    def _local(self, ops: list[Op]) -> None:
        """Applies this replica's own ops (already validated) and queues them for replication."""
        with self.lock:
            now = time.monotonic()
            for op in self._apply_fresh_attrs(ops):  # local attribute ops are the newest: most go here
                reason = self._apply(op, now)
                if reason is not None:  # validated before; a reason here is a bug in the caller
                    raise DsrError(reason)
            self._outbox.extend(ops)
            events, self._events = self._events, []
            self._attr_events = {}
        self._emit(events)

    def take_outbox(self) -> list[Op]:
        with self.lock:
            out, self._outbox = self._outbox, []
        return out

    def _stamp(self) -> tuple[int, int]:
        return self.clock.now(), self.agent_id

    def _typed(self, attrs: dict[str, Any] | None) -> list[tuple[str, int, Any]]:
        out = []
        for name, value in (attrs or {}).items():
            try:
                if isinstance(value, Typed):
                    code, v = value.code, check_attr(name, value.code, value.value)
                else:
                    code, v = infer(name, value)
            except AttrTypeError as err:
                raise DsrError(str(err)) from None
            out.append((name, code, v))
        return out

    def insert_node(self, type: str, name: str | None = None, attrs: dict[str, Any] | None = None,
                    node_id: int | None = None, creator: int | None = None) -> int:
        """Inserts a node; returns its id. Attribute values are plain Python values or `Typed(code, v)`.
        `creator`: the agent the node says made it (default this graph's; a file read for viewing keeps
        the file's)."""
        if not isinstance(type, str) or not type:
            raise DsrError(f"node type {type!r} must be a non-empty string")
        typed = self._typed(attrs)
        with self.lock:
            nid = self.ids.new_id() if node_id is None else int(node_id)
            if nid in self._nodes or self.is_dead(nid):
                raise DsrError(f"node id {nid} is already used")  # a deleted node's too: never reused
            if name and self._names.get(name):
                raise DsrError(f"node name {name!r} is already taken by node {min(self._names[name])}")
            t, a = self._stamp()
            ops: list[Op] = [NodeOp(nid, t, a, True, name or "", type,
                                    self.agent_id if creator is None else int(creator))]
            ops += [NodeAttrOp(nid, n, t, a, c, v, True) for n, c, v in typed]
            self._local(ops)
        return nid

    def update_node_attrs(self, node: int | str, attrs: dict[str, Any]) -> None:
        typed = self._typed(attrs)
        with self.lock:
            nid = self._resolve(node)
            t, a = self._stamp()
            self._local([NodeAttrOp(nid, n, t, a, c, v, True) for n, c, v in typed])

    def remove_node_attr(self, node: int | str, name: str) -> None:
        with self.lock:
            nid = self._resolve(node)
            r = self._nattrs.get(nid, {}).get(name)
            if r is None or not r[4]:
                raise DsrError(f"node {nid} has no attribute {name!r}")
            t, a = self._stamp()
            self._local([NodeAttrOp(nid, name, t, a, 0, None, False)])

    def remove_edge_attr(self, src: int | str, dst: int | str, type: str, name: str) -> None:
        with self.lock:
            s, d = self._resolve(src, "edge from"), self._resolve(dst, "edge to")
            r = self._eattrs.get((s, d, type), {}).get(name)
            if not self._visible_edge((s, d, type)) or r is None or not r[4]:
                raise DsrError(f"{type} edge {s}->{d} has no attribute {name!r}")
            t, a = self._stamp()
            self._local([EdgeAttrOp(s, d, type, name, t, a, 0, None, False)])

    def delete_node(self, node: int | str) -> None:
        with self.lock:
            nid = self._resolve(node)
            cur = self._nodes[nid]
            t, a = self._stamp()
            self._local([NodeOp(nid, t, a, False, cur[2], cur[3], cur[4])])

    def insert_or_assign_edge(self, src: int | str, dst: int | str, type: str,
                              attrs: dict[str, Any] | None = None) -> None:
        if not isinstance(type, str) or not type:
            raise DsrError(f"edge type {type!r} must be a non-empty string")
        typed = self._typed(attrs)
        with self.lock:
            s, d = self._resolve(src, "edge from"), self._resolve(dst, "edge to")
            k = (s, d, type)
            t, a = self._stamp()
            e = self._edges.get(k)
            ops: list[Op] = [] if e is not None and e[2] else [EdgeOp(s, d, type, t, a, True)]
            ops += [EdgeAttrOp(s, d, type, n, t, a, c, v, True) for n, c, v in typed]
            self._local(ops)

    def delete_edge(self, src: int | str, dst: int | str, type: str) -> None:
        with self.lock:
            s, d = self._resolve(src, "edge from"), self._resolve(dst, "edge to")
            e = self._edges.get((s, d, type))
            if e is None or not e[2]:
                raise DsrError(f"no {type} edge {s}->{d}")
            t, a = self._stamp()
            self._local([EdgeOp(s, d, type, t, a, False)])

    def insert_or_assign_rt(self, parent: int | str, child: int | str, translation_mm: Any,
                            rotation_euler_xyz: Any) -> None:
        """The RT edge parent->child (mm, rad) plus the child's `parent` and `level` attributes."""
        with self.lock:
            p, c = self._resolve(parent, "RT edge from"), self._resolve(child, "RT edge to")
            for k in list(self._adj.get(c, ())):
                if k[1] == c and k[2] == RT and k[0] != p and self._visible_edge(k):
                    self.delete_edge(k[0], c, RT)  # a node has one RT parent
            level = self.get_node(p).get("level", 0) + 1
            self.insert_or_assign_edge(p, c, RT, {"rt_translation": list(translation_mm),
                                                  "rt_rotation_euler_xyz": list(rotation_euler_xyz)})
            node = self.get_node(c)
            if node.get("parent") != p or node.get("level") != level:
                self.update_node_attrs(c, {"parent": p, "level": level})

    # ---- reading -----------------------------------------------------------------------------------

    def _resolve(self, node: int | str, what: str = "node") -> int:
        nid = self.id_of(node)
        if nid is None:
            raise DsrError(f"{what} {node!r}: no such node")
        return nid

    def id_of(self, node: int | str) -> int | None:
        """The id of a live node given its id, its name, or its id as a decimal string."""
        with self.lock:
            if isinstance(node, int) and not isinstance(node, bool):
                return node if node in self._nodes else None
            if not isinstance(node, str):
                return None
            ids = self._names.get(node)
            if ids:
                return min(ids)
            if node.isdigit() and int(node) in self._nodes:
                return int(node)
            if "_" in node:  # a generated name `<type>_<hex id>`
                try:
                    nid = int(node.rsplit("_", 1)[1], 16)
                except ValueError:
                    return None
                if nid in self._nodes and self.node_name(nid) == node:
                    return nid
            return None

    def node_name(self, nid: int) -> str:
        cur = self._nodes[nid]
        name = cur[2]
        if name and min(self._names.get(name, {nid})) == nid:
            return name
        return f"{cur[3]}_{nid:x}"

    def get_node(self, node: int | str) -> Node:
        with self.lock:
            nid = self._resolve(node)
            cur = self._nodes[nid]
            attrs = {n: Attr(r[3], r[2], r[0], r[1]) for n, r in self._nattrs.get(nid, {}).items() if r[4]}
            return Node(nid, self.node_name(nid), cur[3], cur[4], attrs)

    def find_node(self, node: int | str) -> Node | None:
        try:
            return self.get_node(node)
        except DsrError:
            return None

    def nodes(self, type: str | None = None) -> list[Node]:
        with self.lock:
            return [self.get_node(n) for n, cur in self._nodes.items() if type is None or cur[3] == type]

    def __len__(self) -> int:
        return len(self._nodes)

    def __contains__(self, node: object) -> bool:
        return isinstance(node, (int, str)) and self.id_of(node) is not None

    def edges(self, node: int | str | None = None, type: str | None = None) -> list[Edge]:
        """Visible edges, all or those touching `node`, optionally of one type."""
        with self.lock:
            keys: Iterable[EdgeKey]
            if node is None:
                keys = list(self._edges)
            else:
                keys = list(self._adj.get(self._resolve(node), ()))
            out = []
            for k in keys:
                if (type is None or k[2] == type) and self._visible_edge(k):
                    out.append(self._edge(k))
            return out

    def _visible_edge(self, k: EdgeKey) -> bool:
        e = self._edges.get(k)
        return e is not None and e[2] and k[0] in self._nodes and k[1] in self._nodes

    def _edge(self, k: EdgeKey) -> Edge:
        attrs = {n: Attr(r[3], r[2], r[0], r[1]) for n, r in self._eattrs.get(k, {}).items() if r[4]}
        return Edge(k[0], k[1], k[2], attrs)

    def get_edge(self, src: int | str, dst: int | str, type: str) -> Edge | None:
        with self.lock:
            s, d = self.id_of(src), self.id_of(dst)
            if s is None or d is None or not self._visible_edge((s, d, type)):
                return None
            return self._edge((s, d, type))

    def rt_parent(self, nid: int) -> tuple[int, Edge] | None:
        """The RT parent of a node and the RT edge from it (the newest if replicas raced)."""
        with self.lock:
            best = None
            for k in self._adj.get(nid, ()):
                if k[1] == nid and k[2] == RT and self._visible_edge(k):
                    e = self._edges[k]
                    if best is None or (e[0], e[1]) > best[0]:
                        best = ((e[0], e[1]), k)
            return None if best is None else (best[1][0], self._edge(best[1]))

    def root(self) -> Node | None:
        with self.lock:
            for t in ROOT_TYPES:
                found = [n for n, cur in self._nodes.items() if cur[3] == t]
                if found:
                    return self.get_node(min(found))
            return None

    def is_dead(self, nid: int) -> bool:
        """Whether node `nid` was deleted here (its tombstone kept, or compacted away)."""
        return nid in self._dead or nid in self._compacted_ids

    @property
    def tombstones(self) -> int:
        with self.lock:
            return len(self._dead)

    def compact_tombstones(self, horizon_ns: int) -> int:
        """Drops the tombstones of nodes deleted before `horizon_ns` (a stamp time, ns since the epoch)
        and from then on ignores the ops for those nodes (their ids are kept); returns how many were
        dropped. Without it a long-running graph keeps one tombstone per node ever deleted.
        Replicas that compact at different moments differ in a few digest buckets meanwhile; the
        tombstones a not yet compacted peer sends back are ignored, so they agree again once both have
        compacted."""
        with self.lock:
            if horizon_ns <= self._oldest_dead:  # the replicator asks every second; mostly nothing is due
                return 0
            gone = []
            oldest: float = float("inf")
            for nid, (t, _a) in self._dead.items():
                if t < horizon_ns:
                    gone.append(nid)
                elif t < oldest:
                    oldest = t
            self._oldest_dead = oldest
            for nid in gone:
                del self._dead[nid]
                b = bucket_of(nid)
                self._bucket_nodes[b].discard(nid)  # a dead node has no other register in its bucket
                self._set_reg(("n", nid), b, None)
            self._compacted_ids.update(gone)
            if gone:
                self.version += 1
                self.compacted += len(gone)
            return len(gone)

    # ---- replication state -----------------------------------------------------------------------------

    def all_ops(self) -> list[Op]:
        """Every register (tombstones and pending ones included) as ops: the whole replica."""
        with self.lock:
            ops: list[Op] = []
            for nid, (t, a) in self._dead.items():
                ops.append(NodeOp(nid, t, a, False, "", "", 0))
            for nid, cur in self._nodes.items():
                ops.append(NodeOp(nid, cur[0], cur[1], True, cur[2], cur[3], cur[4]))
            for nid, attrs in self._nattrs.items():
                for name, r in attrs.items():
                    ops.append(NodeAttrOp(nid, name, r[0], r[1], r[2], r[3], r[4]))
            for k, e in self._edges.items():
                ops.append(EdgeOp(k[0], k[1], k[2], e[0], e[1], e[2]))
            for k, attrs in self._eattrs.items():
                for name, r in attrs.items():
                    ops.append(EdgeAttrOp(k[0], k[1], k[2], name, r[0], r[1], r[2], r[3], r[4]))
            return ops

    def bucket_ops(self, buckets: Iterable[int]) -> list[Op]:
        """Every register of the given digest buckets, as ops (what a repair sends)."""
        with self.lock:
            out: list[Op] = []
            for b in buckets:
                for nid in self._bucket_nodes[b]:
                    out.extend(self._node_ops(nid))
            return out

    def digest(self) -> list[int]:
        with self.lock:
            self._refresh_digest()
            return list(self.buckets)

    @property
    def registers(self) -> int:
        with self.lock:
            return (len(self._dead) + len(self._nodes) + sum(len(a) for a in self._nattrs.values())
                    + len(self._edges) + sum(len(a) for a in self._eattrs.values()))



@dataclass(frozen=True)
class Typed:
    """An attribute value with an explicit DSR type code, e.g. `Typed(7, 42)` for a uint64."""

    code: int
    value: Any
