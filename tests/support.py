"""Helpers shared by the tests (imported as `from support import ...`; pytest puts tests/ on the path)."""

from __future__ import annotations

import os
import socket
import threading
import time
from collections.abc import Callable

from mmr import messages
from mmr.messages import ComponentStatus, DetectedObjects
from mmr.transport import Transport


def wait_for(predicate: Callable[[], bool], timeout: float, what: str, poll: float = 0.02) -> None:
    """Polls `predicate` until it holds; fails the test naming `what` after `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(poll)


def port_is_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


class PortPool:
    """The loopback ports of one test area's range, each handed out once and only when free.

    Every area of the suite has its own range so that Zenoh sessions of different tests never meet;
    each pytest process starts at its own offset in the range, so two runs at once rarely collide.
    """

    def __init__(self, first: int, last: int) -> None:
        self.first, self.last = first, last
        size = last - first + 1
        offset = os.getpid() % size
        self._ports = iter([first + (offset + i) % size for i in range(size)])

    def take(self) -> int:
        for port in self._ports:
            if port_is_free(port):
                return port
        raise RuntimeError(f"the test ports {self.first}-{self.last} are all used up")


class Watcher:
    """Collects decoded messages of one key and the latest status heartbeats in this (test) process."""

    def __init__(self, transport: Transport, key: str, status_key: str) -> None:
        self.lock = threading.Lock()
        self.received: list[DetectedObjects] = []
        self.status: ComponentStatus | None = None
        transport.subscriber(key, self._on_data)
        transport.subscriber(status_key, self._on_status)

    def _on_data(self, sample) -> None:
        with self.lock:
            self.received.append(messages.decode(sample.payload.to_bytes(), DetectedObjects))

    def _on_status(self, sample) -> None:
        self.status = messages.decode(sample.payload.to_bytes(), ComponentStatus)
