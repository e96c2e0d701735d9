"""Transports for replication: an in-process network you control (for tests and simulations) and Zenoh.

`InProcNetwork` holds the messages in flight between named endpoints and delivers them when `pump()` is
called, losing, duplicating and reordering them with the given probabilities (seeded, so a failing run
can be replayed), and not delivering across a `partition()` until `heal()`.

`ZenohTransport` maps the channels onto key expressions under `dsr/<graph>/`:
`delta/<agent>` (DeltaBatch), `digest/<agent>`, `ack/<agent>`, and the queryable `snapshot/<agent>` that
answers a joining participant with the whole replica. Puts use BLOCK congestion control. Received payloads
are handed to a worker thread, so Zenoh's callback thread only enqueues (and waits when `queue_size`
messages are queued: back-pressure, not loss).
"""

from __future__ import annotations

import logging
import queue
import random
import threading
from collections.abc import Callable
from typing import Any

log = logging.getLogger("mmr.dsr")


class InProcNetwork:
    def __init__(self, seed: int = 0, loss: float = 0.0, duplicate: float = 0.0,
                 reorder: float = 0.0) -> None:
        self.rng = random.Random(seed)
        self.loss, self.duplicate, self.reorder = loss, duplicate, reorder
        self.endpoints: dict[str, InProcTransport] = {}
        self.in_flight: list[tuple[str, str, str, bytes]] = []  # (src, dst, channel, payload)
        self.groups: list[set[str]] | None = None
        self.delivered = 0
        self.lost = 0

    def endpoint(self, name: str) -> InProcTransport:
        t = InProcTransport(self, name)
        self.endpoints[name] = t
        return t

    def partition(self, *groups: set[str]) -> None:
        self.groups = [set(g) for g in groups]

    def heal(self) -> None:
        self.groups = None

    def connected(self, a: str, b: str) -> bool:
        return self.groups is None or any(a in g and b in g for g in self.groups)

    def _send(self, src: str, channel: str, payload: bytes) -> None:
        for dst in self.endpoints:
            if dst == src:
                continue
            if not self.connected(src, dst) or self.rng.random() < self.loss:
                self.lost += 1
                continue
            copies = 2 if self.rng.random() < self.duplicate else 1
            for _ in range(copies):
                self.in_flight.append((src, dst, channel, payload))

    def pump(self, max_messages: int | None = None) -> int:
        """Delivers messages in flight (reordered with probability `reorder`); returns how many."""
        n = 0
        while self.in_flight and (max_messages is None or n < max_messages):
            i = self.rng.randrange(len(self.in_flight)) if self.rng.random() < self.reorder else 0
            _src, dst, channel, payload = self.in_flight.pop(i)
            ep = self.endpoints.get(dst)
            if ep is not None and ep.receiver is not None:
                ep.receiver(channel, payload)
            n += 1
        self.delivered += n
        return n


class InProcTransport:
    def __init__(self, network: InProcNetwork, name: str) -> None:
        self.network = network
        self.name = name
        self.receiver: Callable[[str, bytes], None] | None = None
        self.provider: Callable[[], bytes] | None = None

    def publish(self, channel: str, payload: bytes) -> None:
        self.network._send(self.name, channel, payload)

    def set_receiver(self, fn: Callable[[str, bytes], None]) -> None:
        self.receiver = fn

    def set_snapshot_provider(self, fn: Callable[[], bytes]) -> None:
        self.provider = fn

    def query_snapshot(self, timeout: float) -> list[bytes]:
        return [ep.provider() for name, ep in self.network.endpoints.items()
                if name != self.name and ep.provider is not None and self.network.connected(self.name, name)]

    def close(self) -> None:
        self.network.endpoints.pop(self.name, None)


def zenoh_config(listen: list[str], connect: list[str]) -> Any:
    """A peer-mode Zenoh config: loopback endpoints as given, multicast scouting off."""
    import json

    import zenoh

    return zenoh.Config.from_json5(json.dumps({
        "mode": "peer",
        "listen": {"endpoints": listen},
        "connect": {"endpoints": connect},
        "scouting": {"multicast": {"enabled": False}},
    }))


class ZenohTransport:
    """Replication channels of graph `graph` for agent `agent_id` over an open Zenoh session."""

    def __init__(self, session: Any, graph: str, agent_id: int, prefix: str = "dsr",
                 queue_size: int = 10_000) -> None:
        import zenoh

        self.session = session
        self.base = f"{prefix}/{graph}"
        self.agent_id = agent_id
        self.receiver: Callable[[str, bytes], None] | None = None
        self.provider: Callable[[], bytes] | None = None
        self.received = 0
        self.processed = 0
        # bounded: when the worker falls behind, Zenoh's thread waits, which pushes back to the BLOCK
        # publishers instead of growing without limit (nothing is dropped)
        self._queue: queue.Queue[tuple[str, bytes] | None] = queue.Queue(maxsize=queue_size)
        self._pubs = {ch: session.declare_publisher(f"{self.base}/{ch}/{agent_id}",
                                                    congestion_control=zenoh.CongestionControl.BLOCK,
                                                    reliability=zenoh.Reliability.RELIABLE)
                      for ch in ("delta", "digest", "ack")}
        self._subs = [session.declare_subscriber(f"{self.base}/{ch}/*", self._callback(ch))
                      for ch in ("delta", "digest", "ack")]
        self._queryable = session.declare_queryable(f"{self.base}/snapshot/{agent_id}", self._on_query)
        self._worker = threading.Thread(target=self._work, name=f"dsr-rx-{graph}", daemon=True)
        self._worker.start()

    def _callback(self, channel: str) -> Callable[[Any], None]:
        own = f"/{self.agent_id}"

        def cb(sample: Any) -> None:
            # our own key: our own messages, or those of another participant misconfigured with our agent
            # id; digests still go through, so that the replica can tell (Digest.instance)
            if channel != "digest" and str(sample.key_expr).endswith(own):
                return
            self.received += 1
            self._queue.put((channel, sample.payload.to_bytes()))
        return cb

    def _work(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            if self.receiver is not None:
                try:
                    self.receiver(*item)
                except Exception:
                    log.exception("dsr: applying a received %s message failed", item[0])
            self.processed += 1

    def _on_query(self, query: Any) -> None:
        if self.provider is None:
            return
        try:
            query.reply(f"{self.base}/snapshot/{self.agent_id}", self.provider())
        except Exception:
            log.exception("dsr: answering a snapshot query failed")

    def publish(self, channel: str, payload: bytes) -> None:
        self._pubs[channel].put(payload)

    def set_receiver(self, fn: Callable[[str, bytes], None]) -> None:
        self.receiver = fn

    def set_snapshot_provider(self, fn: Callable[[], bytes]) -> None:
        self.provider = fn

    def query_snapshot(self, timeout: float) -> list[bytes]:
        out = []
        replies = self.session.get(f"{self.base}/snapshot/*", timeout=timeout)
        for reply in replies:
            if reply.ok is not None and not str(reply.ok.key_expr).endswith(f"/{self.agent_id}"):
                out.append(reply.ok.payload.to_bytes())
        return out

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self._queryable.undeclare()
        for p in self._pubs.values():
            p.undeclare()
        try:
            self._queue.put(None, timeout=5.0)
        except queue.Full:
            log.warning("dsr: %d received messages left unapplied at close", self._queue.qsize())
        self._worker.join(timeout=2.0)
