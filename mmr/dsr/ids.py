"""Unique 64-bit node ids and hybrid-logical-clock stamps.

A node id is DSR's: a 40-bit time in 10 ms ticks since 2020-01-01, a 12-bit counter and the 12-bit
agent id, `(tick << 24) | (counter << 12) | agent_id`, so two agents never mint the same id as long as
agent ids are unique and below 4096. Ticks never go backwards: when the counter runs out within one
tick (4096 ids in 10 ms) the generator borrows the next tick.

A stamp is `(t, agent_id)` with `t` an integer in nanoseconds from a hybrid logical clock: never below
wall-clock time, always above every stamp this agent made or saw, so a change made after seeing another
always wins over it under last-writer-wins, and equal times are broken by agent id.
"""

from __future__ import annotations

import threading
import time

MAX_AGENT_ID = 4095
MAX_STAMP = 1 << 63
"""Stamps (ns) at or beyond this (the year 2262) are refused: the clock's next stamp must still fit in the
uint64 of the wire, or one remote stamp of 2**64 - 1 would stop this agent from publishing."""
LAST_TICKS = 360_000  # the last hour of the 40-bit tick (the year 2368): ids there leave no room to mint
EPOCH_S = 1577836800.0  # 2020-01-01T00:00:00Z
TICK_S = 0.01


def check_agent_id(agent_id: int) -> int:
    if isinstance(agent_id, bool) or not isinstance(agent_id, int) or not 0 <= agent_id <= MAX_AGENT_ID:
        raise ValueError(f"agent_id {agent_id!r} must be an integer in [0, {MAX_AGENT_ID}] (12 bits, as DSR)")
    return agent_id


def split_id(node_id: int) -> tuple[int, int, int]:
    """(tick, counter, agent_id) of a node id."""
    return node_id >> 24, (node_id >> 12) & 0xFFF, node_id & 0xFFF


class IdGenerator:
    def __init__(self, agent_id: int) -> None:
        self.agent_id = check_agent_id(agent_id)
        self._tick = 0
        self._counter = 0
        self._lock = threading.Lock()

    def observe(self, node_id: int) -> None:
        """Makes later ids greater than `node_id` if it is one of ours (after a restore). An id in the
        tick's last hour (garbage, or a duplicate agent id) is not followed: after it the 40-bit tick
        would run out and the next id would not fit in 64 bits."""
        tick, counter, agent = split_id(node_id)
        if agent == self.agent_id and tick < (1 << 40) - LAST_TICKS:
            with self._lock:
                if (tick, counter) >= (self._tick, self._counter):
                    self._tick, self._counter = tick, counter + 1

    def new_id(self) -> int:
        with self._lock:
            now = int((time.time() - EPOCH_S) / TICK_S) & ((1 << 40) - 1)
            if now > self._tick:
                self._tick, self._counter = now, 0
            if self._counter > 0xFFF:
                self._tick, self._counter = self._tick + 1, 0
            node_id = (self._tick << 24) | (self._counter << 12) | self.agent_id
            self._counter += 1
            return node_id


class Clock:
    """Hybrid logical clock in integer nanoseconds."""

    def __init__(self) -> None:
        self._last = 0
        self._lock = threading.Lock()

    def now(self) -> int:
        with self._lock:
            t = max(time.time_ns(), self._last + 1)
            self._last = t
            return t

    def observe(self, t: int) -> None:
        if t > self._last:
            with self._lock:
                if t > self._last:
                    self._last = t
