"""The RFID locator component: reads and odometry in over Zenoh, identified persons out.

    python -m components.rfid_locator etc/rfid_locator.toml

Subscribes to `<robot>/sensors/rfid/<reader.name>` (RfidReads, from the simulator or a reader's adapter,
see `sources.py`) and `<robot>/odom` (Odometry), publishes DetectedObjects on
`<robot>/objects/<output.generator>` (BLOCK). The work is `worker.RfidWorker`'s; this class only
connects it to the runtime, whose heartbeat then carries the worker's counters and rejections by reason.
"""

from __future__ import annotations

import time

from components.rfid_locator.settings import RfidLocatorConfig
from components.rfid_locator.worker import RfidWorker
from mmr.component import Component
from mmr.messages import DetectedObjects, Odometry, RfidReads


class RfidLocator(Component[RfidLocatorConfig]):
    """RFID tag locator: per-antenna RSSI windows -> located, identified persons."""

    config_type = RfidLocatorConfig
    period = 0.25  # seconds between checks for windows left open by a silent stream (idle_flush_s)

    def prepare(self) -> None:
        self.worker = RfidWorker(self.config, on_reject=self._on_reject, on_count=self.count)

    def setup(self) -> None:
        cfg = self.config
        self.out = self.publisher(self.key("objects", cfg.output.generator), block=True)
        self.subscribe(self.key("sensors", "rfid", cfg.reader.name), RfidReads, self.on_reads)
        self.subscribe(self.key("odom"), Odometry, self.on_odometry)
        self._last_input = time.monotonic()
        self._reported_unknown: set[str] = set()

    def on_reads(self, msg: RfidReads, key: str) -> None:
        self._last_input = time.monotonic()
        self._publish(self.worker.on_reads(msg))
        for epc in self.worker.unknown_epcs.keys() - self._reported_unknown:
            self._reported_unknown.add(epc)
            self.log.warning("unknown EPC %s on %s: not in [people], counted under rejected 'unknown_epc'",
                             epc, key)

    def on_odometry(self, msg: Odometry, key: str) -> None:
        self._last_input = time.monotonic()
        self._publish(self.worker.on_odometry(msg))

    def step(self) -> None:
        if time.monotonic() - self._last_input >= self.config.window.idle_flush_s:
            self._publish(self.worker.flush())

    def teardown(self) -> None:
        self._publish(self.worker.flush())

    def _publish(self, messages: list[DetectedObjects]) -> None:
        for m in messages:
            self.out.put(m)

    def _on_reject(self, reason: str, detail: str) -> None:
        self.reject(reason, detail)
