"""A graph replica on Zenoh, from config: what an agent (or `mmr inspect`) holds to take part in a graph.

    with Participant(session, DsrSection(graph="world", agent_id=7)) as p:
        p.graph.insert_node("person", "person_1")     # replicated by the background runner

On start the participant restores its store (when it has one), attaches it, joins (asks the peers for
their whole replica) and starts the runner: flush every `flush_period`, digest every `digest_period`,
and, when it has a store, a commit every `commit_period` followed by an `Ack` on `dsr/<graph>/ack/<agent>`.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Annotated, Any

import msgspec

from mmr.dsr.graph import Graph
from mmr.dsr.ids import MAX_AGENT_ID
from mmr.dsr.replica import Replica, Runner
from mmr.dsr.store import Store
from mmr.dsr.transport import ZenohTransport
from mmr.keys import segment_problem

log = logging.getLogger("mmr.dsr")


class DsrSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """`[dsr]`: which graph to take part in, and how to replicate and persist it."""

    graph: str = "world"
    """The graph's name; its keys are `dsr/<graph>/...`."""
    agent_id: Annotated[int, msgspec.Meta(ge=0, le=MAX_AGENT_ID)]
    """This participant's agent id, unique in the graph (12 bits: it is part of every node id minted)."""
    store: str = ""
    """SQLite file holding the graph (WAL); empty: no persistence (only the graph-store agent needs one)."""
    synchronous: str = "NORMAL"
    """SQLite `synchronous`: NORMAL survives a killed process, FULL also a power loss (slower commits)."""
    flush_period: Annotated[float, msgspec.Meta(gt=0.0, le=1.0)] = 0.005
    """Seconds between sends of this replica's changes (batches of up to `max_batch` deltas)."""
    max_batch: Annotated[int, msgspec.Meta(ge=1, le=1_000_000)] = 4000
    """Most deltas in one message."""
    digest_period: Annotated[float, msgspec.Meta(gt=0.0, le=600.0)] = 1.0
    """Seconds between anti-entropy digests; lost deltas are repaired within about two periods."""
    pending_timeout: Annotated[float, msgspec.Meta(gt=0.0)] = 10.0
    """Seconds a delta for a node not seen yet is kept before it is rejected as `missing node`."""
    tombstone_horizon: Annotated[float, msgspec.Meta(ge=0.0)] = 3600.0
    """Seconds a deleted node's tombstone is kept (and replicated) before it is compacted; 0: for ever. A
    participant cut off for longer must rejoin (restart with `join_timeout` > 0) rather than catch up."""
    join_timeout: Annotated[float, msgspec.Meta(ge=0.0, le=60.0)] = 1.0
    """Seconds to wait for the peers' whole graph on joining (0: do not join)."""
    commit_period: Annotated[float, msgspec.Meta(gt=0.0, le=10.0)] = 0.05
    """Seconds between store commits (each followed by an Ack): batches writes at high change rates."""
    prefix: str = "dsr"
    """First key segment of the graph's keys."""

    def __post_init__(self) -> None:
        for field in ("graph", "prefix"):
            problem = segment_problem(getattr(self, field))
            if problem:
                raise ValueError(f"{field} {problem}")
        if self.synchronous.upper() not in ("OFF", "NORMAL", "FULL", "EXTRA"):
            raise ValueError(f"synchronous {self.synchronous!r} is not OFF, NORMAL, FULL or EXTRA")


class Participant:
    def __init__(self, session: Any, config: DsrSection, *, join: bool = True) -> None:
        self.config = config
        self.graph = Graph(config.agent_id, config.graph)
        self.store: Store | None = None
        self.restored = 0
        if config.store:
            self.store = Store(config.store, config.synchronous)
            self.restored = self.store.restore(self.graph)
            self.store.attach(self.graph)
        self.transport = ZenohTransport(session, config.graph, config.agent_id, config.prefix)
        self.replica = Replica(self.graph, self.transport, max_batch=config.max_batch,
                               pending_timeout=config.pending_timeout,
                               tombstone_horizon=config.tombstone_horizon)
        self.joined = 0
        if join and config.join_timeout > 0:
            self.joined = self._join(config.join_timeout)
        self._marks: dict[str, int] = {}
        self.durable_marks: dict[str, int] = self.store.marks() if self.store is not None else {}
        self._marks_lock = threading.Lock()
        self._last_commit = 0.0
        self.runner = Runner(self.replica, config.flush_period, config.digest_period,
                             after_flush=self._periodic_commit if self.store is not None else None).start()

    def _join(self, timeout: float) -> int:
        """Joins; a session just opened may not see the peers' queryables yet, so ask until `timeout`."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            answered = self.replica.join(max(0.05, left))
            if answered or time.monotonic() + 0.1 >= deadline:
                return answered
            time.sleep(0.1)

    def _periodic_commit(self) -> None:
        now = time.monotonic()
        if now - self._last_commit >= self.config.commit_period:
            self._last_commit = now
            self.commit()

    def mark(self, name: str, value: int) -> None:
        """Records an application mark, made durable (and acknowledged) with the next commit."""
        with self._marks_lock:
            self._marks[name] = value

    def commit(self) -> int:
        """Commits the store (changes and marks) and, if anything was written, publishes an Ack."""
        if self.store is None:
            return 0
        with self._marks_lock:
            marks, self._marks = self._marks, {}
            n = self.store.commit(marks or None)
            self.durable_marks.update(marks)
            durable = dict(self.durable_marks)
        if n or marks:
            self.replica.publish_ack(self.store.committed, durable)
        return n

    def close(self) -> None:
        self.runner.stop()
        self.commit()
        self.transport.close()
        if self.store is not None:
            self.store.close()

    def __enter__(self) -> Participant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
