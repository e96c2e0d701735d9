"""Replication of one graph replica: sending its deltas, applying others', anti-entropy and join.

A `Replica` joins a `Graph` to a transport (`transport.py`: in-process for tests, Zenoh for real):

- `flush()` sends the graph's outbox (its own changes) as `DeltaBatch`es of at most `max_batch` ops;
- received batches are applied (any order; duplicates are harmless; rejected ops are counted by reason);
- `send_digest()` publishes the 256-bucket digest; a peer whose digest differs from ours in the same
  buckets twice running gets our registers of those buckets (at most `repair_max_ops` per digest). Both
  sides do this, so whatever was lost, or happened on the other side of a partition, is repaired within
  two digest periods once messages flow again; asking twice filters out buckets that only differ because
  deltas are in flight;
- `join()` asks every peer for its whole replica (the snapshot queryable) and merges the answers;
- `tick()` is the periodic work: flush, digest, expiry of ops whose node never came, and the compaction
  of tombstones older than `tombstone_horizon` seconds (0: kept for ever).
"""

from __future__ import annotations

import logging
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

from mmr.dsr.graph import Graph, Rejection
from mmr.dsr.ops import Ack, DeltaBatch, DeltaError, Digest, Op, decode, encode

log = logging.getLogger("mmr.dsr")


class Transport(Protocol):
    def publish(self, channel: str, payload: bytes) -> None: ...
    def set_receiver(self, fn: Callable[[str, bytes], None]) -> None: ...
    def set_snapshot_provider(self, fn: Callable[[], bytes]) -> None: ...
    def query_snapshot(self, timeout: float) -> list[bytes]: ...
    def close(self) -> None: ...


@dataclass
class ReplicaStats:
    batches_sent: int = 0
    ops_sent: int = 0
    batches_received: int = 0
    ops_received: int = 0
    digests_sent: int = 0
    digests_received: int = 0
    repairs_sent: int = 0
    repair_ops_sent: int = 0
    decode_errors: int = 0
    agent_id_clashes: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    last_rejection: str = ""


class Replica:
    def __init__(self, graph: Graph, transport: Transport, *, max_batch: int = 4000,
                 repair_max_ops: int = 50_000, pending_timeout: float = 10.0,
                 tombstone_horizon: float = 0.0) -> None:
        if not tombstone_horizon >= 0.0:
            raise ValueError(f"tombstone_horizon must be >= 0 s (0: keep them), got {tombstone_horizon!r}")
        self.tombstone_horizon = tombstone_horizon
        self.graph = graph
        self.transport = transport
        self.max_batch = max_batch
        self.repair_max_ops = repair_max_ops
        self.pending_timeout = pending_timeout
        self.stats = ReplicaStats()
        self.on_ack: Callable[[Ack], None] | None = None
        self.on_rejection: Callable[[Rejection], None] | None = None
        self._last_diff: dict[int, set[int]] = {}
        self.instance = random.getrandbits(63) | 1
        self._snapshot: tuple[int, bytes] = (-1, b"")
        self._send_lock = threading.Lock()
        transport.set_receiver(self.handle)
        transport.set_snapshot_provider(self.snapshot)

    # ---- sending -----------------------------------------------------------------------------------

    def _send_ops(self, ops: list[Op]) -> None:
        for i in range(0, len(ops), self.max_batch):
            chunk = ops[i:i + self.max_batch]
            batch = DeltaBatch(graph=self.graph.name, sender=self.graph.agent_id, ops=chunk)
            self.transport.publish("delta", encode(batch))
            self.stats.batches_sent += 1
            self.stats.ops_sent += len(chunk)

    def flush(self) -> int:
        """Sends this replica's changes made since the last flush; returns how many ops."""
        with self._send_lock:
            ops = self.graph.take_outbox()
            if ops:
                self._send_ops(ops)
            return len(ops)

    def send_digest(self) -> None:
        d = Digest(graph=self.graph.name, sender=self.graph.agent_id, buckets=self.graph.digest(),
                   registers=self.graph.registers, instance=self.instance)
        self.transport.publish("digest", encode(d))
        self.stats.digests_sent += 1

    def publish_ack(self, committed: int, marks: dict[str, int] | None = None) -> None:
        self.transport.publish("ack", encode(Ack(graph=self.graph.name, sender=self.graph.agent_id,
                                                 committed=committed, marks=marks or {})))

    def snapshot(self) -> bytes:
        """The whole replica as one message (cached until the graph changes: joins to a quiet graph, or
        several at once, cost one encoding)."""
        with self.graph.lock:
            version = self.graph.version
            if self._snapshot[0] == version:
                return self._snapshot[1]
            ops = self.graph.all_ops()
        batch = DeltaBatch(graph=self.graph.name, sender=self.graph.agent_id, ops=ops, snapshot=True)
        payload = encode(batch)
        self._snapshot = (version, payload)
        return payload

    def tick(self) -> None:
        self.flush()
        self.send_digest()
        for r in self.graph.expire_pending(self.pending_timeout):
            self._rejected(r)
        if self.tombstone_horizon > 0.0:
            self.graph.compact_tombstones(self.graph.clock.now() - int(self.tombstone_horizon * 1e9))

    # ---- receiving ---------------------------------------------------------------------------------

    def _rejected(self, r: Rejection) -> None:
        kind = r.reason.split(":", 1)[0]
        self.stats.rejected[kind] = self.stats.rejected.get(kind, 0) + 1
        self.stats.last_rejection = r.reason
        log.warning("dsr %s: rejected %s", self.graph.name, r.reason)
        if self.on_rejection is not None:
            self.on_rejection(r)

    def handle(self, channel: str, payload: bytes) -> None:
        try:
            msg = decode(payload)
        except DeltaError as err:
            self.stats.decode_errors += 1
            self.stats.last_rejection = str(err)
            log.warning("dsr %s: %s", self.graph.name, err)
            return
        if msg.graph != self.graph.name:
            return
        if msg.sender == self.graph.agent_id:
            if isinstance(msg, Digest) and msg.instance != self.instance:
                self.stats.agent_id_clashes += 1
                if self.stats.agent_id_clashes <= 3:
                    log.error("dsr %s: another participant uses agent id %d: node ids and stamps will "
                              "collide; give each participant its own [dsr] agent_id", self.graph.name,
                              self.graph.agent_id)
            return
        if isinstance(msg, DeltaBatch):
            self.stats.batches_received += 1
            self.stats.ops_received += len(msg.ops)
            for r in self.graph.apply(msg.ops):
                self._rejected(r)
        elif isinstance(msg, Digest):
            self.stats.digests_received += 1
            self._on_digest(msg)
        elif isinstance(msg, Ack) and self.on_ack is not None:
            self.on_ack(msg)

    def _on_digest(self, d: Digest) -> None:
        ours = self.graph.digest()
        if len(d.buckets) != len(ours):
            self.stats.decode_errors += 1
            self.stats.last_rejection = (f"digest from agent {d.sender} has {len(d.buckets)} buckets, "
                                         f"not {len(ours)}")
            return
        diff = {i for i, (a, b) in enumerate(zip(ours, d.buckets, strict=False)) if a != b}
        repair = diff & self._last_diff.get(d.sender, set())
        self._last_diff[d.sender] = diff
        if not repair:
            return
        ops = self.graph.bucket_ops(sorted(repair))[: self.repair_max_ops]
        if ops:
            with self._send_lock:
                self._send_ops(ops)
            self.stats.repairs_sent += 1
            self.stats.repair_ops_sent += len(ops)

    def join(self, timeout: float = 2.0) -> int:
        """Merges the whole replicas of the peers that answer; returns how many answered."""
        answers = self.transport.query_snapshot(timeout)
        for payload in answers:
            self.handle("delta", payload)
        return len(answers)


class Runner:
    """Calls `replica.flush()` every `flush_period` s and `replica.tick()` every `digest_period` s."""

    def __init__(self, replica: Replica, flush_period: float = 0.005, digest_period: float = 1.0,
                 after_flush: Callable[[], None] | None = None) -> None:
        self.replica = replica
        self.flush_period = flush_period
        self.digest_period = digest_period
        self.after_flush = after_flush
        self.errors = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"dsr-{replica.graph.name}", daemon=True)

    def start(self) -> Runner:
        self._thread.start()
        return self

    def _run(self) -> None:
        next_digest = time.monotonic() + self.digest_period
        while not self._stop.wait(self.flush_period):
            try:
                self.replica.flush()
                if self.after_flush is not None:
                    self.after_flush()
                if time.monotonic() >= next_digest:
                    self.replica.tick()
                    next_digest = time.monotonic() + self.digest_period
            except Exception:  # keep replicating; the error is counted and logged (the first few)
                self.errors += 1
                if self.errors <= 3 or self.errors % 1000 == 0:
                    log.exception("dsr %s: periodic replication failed (%d so far)", self.replica.graph.name,
                                  self.errors)

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self.replica.flush()
        if self.after_flush is not None:
            self.after_flush()
