"""The RFID locator component: reads and odometry in over Zenoh, identified persons out.

    python -m components.rfid_locator etc/rfid_locator.toml

Subscribes to `<robot>/sensors/rfid/<reader.name>` (RfidReads, from the simulator or a reader's adapter,
see `sources.py`) and `<robot>/odom` (Odometry), publishes DetectedObjects on
`<robot>/objects/<output.generator>` (BLOCK). The work is `worker.RfidWorker`'s; this class only
connects it to the runtime, whose heartbeat then carries the worker's counters and rejections by reason.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from components.rfid_locator.settings import RfidLocatorConfig
from components.rfid_locator.worker import RfidWorker
from mmr.component import WorkerComponent


class RfidLocator(WorkerComponent[RfidLocatorConfig]):
    """RFID tag locator: per-antenna RSSI windows -> located, identified persons."""

    config_type = RfidLocatorConfig
    period = 0.25  # seconds between checks for windows left open by a silent stream (idle_flush_s)

    def make_worker(self) -> RfidWorker:
        return RfidWorker(self.config, on_reject=self.reject)

    def setup(self) -> None:
        self._last_input = time.monotonic()
        self._unknown_said = 0  # how many of the worker's unknown EPCs (in order of arrival) were said
        super().setup()  # reads and odometry: RfidWorker.inputs

    def _feeding(self, handle: Callable[[Any], Any], may_wait: bool) -> Callable[[Any, str], None]:
        feed = super()._feeding(handle, may_wait)

        def fed(msg: Any, key: str) -> None:
            self._last_input = time.monotonic()
            feed(msg, key)
            unknown = self.worker.unknown_epcs
            if len(unknown) == self._unknown_said:
                return  # the common case, every input: it only grows, and all of it was said
            for epc in list(unknown)[self._unknown_said:]:
                self.log.warning("unknown EPC %s on %s: not in [people], counted under rejected "
                                 "'unknown_epc'", epc, key)
            self._unknown_said = len(unknown)
        return fed

    def step(self) -> None:
        if time.monotonic() - self._last_input >= self.config.window.idle_flush_s:
            self.publish(self.worker.flush())

    def teardown(self) -> None:
        self.publish(self.worker.flush())
        super().teardown()

