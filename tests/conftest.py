"""Shared pytest fixtures: Zenoh test ports, and running a component as its own process."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# The runtime's tests own ports 17100-17199; other areas use their own ranges (see their tests). Each
# pytest process starts at its own offset, so that two test runs at once rarely pick the same port.
_OFFSET = os.getpid() % 100
_RUNTIME_PORTS = iter([17100 + (_OFFSET + i) % 100 for i in range(100)])


def _free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


@pytest.fixture
def runtime_port() -> int:
    """A loopback port of the runtime's range (17100-17199), free now and not handed out before."""
    for port in _RUNTIME_PORTS:
        if _free(port):
            return port
    raise RuntimeError("the runtime tests' ports 17100-17199 are all used up")


class ComponentProcess:
    """A component run as `python -m <module> <config>` with its stderr in a log file."""

    def __init__(self, module: str, config: Path, log: Path, *args: str,
                 env: dict[str, str] | None = None) -> None:
        self.log = log
        self._logfile = log.open("wb")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", module, str(config), *args], cwd=ROOT, stdout=self._logfile,
            stderr=subprocess.STDOUT, env={**os.environ, **(env or {})},
        )

    def stop(self, timeout: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            return self.proc.wait(timeout)
        finally:
            self._logfile.close()

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        self._logfile.close()

    def output(self) -> str:
        return self.log.read_text(errors="replace")


@pytest.fixture
def spawn(tmp_path: Path) -> Iterator:
    """`spawn(module, config, *args)` starts a component process; all are killed at the test's end."""
    started: list[ComponentProcess] = []

    def start(module: str, config: Path, *args: str, env: dict[str, str] | None = None) -> ComponentProcess:
        p = ComponentProcess(module, config, tmp_path / f"{module}-{len(started)}.log", *args, env=env)
        started.append(p)
        return p

    yield start
    for p in started:
        p.kill()
