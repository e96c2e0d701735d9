"""Shared pytest fixtures: Zenoh test ports, and running a component as its own process."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from support import PortPool

ROOT = Path(__file__).resolve().parent.parent

# The runtime's tests own ports 17100-17199; other areas use their own ranges (see their tests).
_RUNTIME_PORTS = PortPool(17100, 17199)


@pytest.fixture
def runtime_port() -> int:
    """A loopback port of the runtime's range (17100-17199), free now and not handed out before."""
    return _RUNTIME_PORTS.take()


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
