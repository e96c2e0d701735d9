"""Reader adapters: how a reader's own protocol gets behind the locator.

The locator consumes `RfidReads` on `<robot>/sensors/rfid/<reader.name>`, whoever produces them; a source
is anything that yields them, stamped with perception time, and a small driver publishes a source on that
key (`mmr rfid publish` for a recording; the simulator, `mmr/sim/rfid.py`, publishes its own reads).
A real reader is one more source:

    class LlrpSource:                      # an LLRP reader (TCP 5084), see docs/rfid.md
        def reads(self) -> Iterator[RfidReads]:
            # ADD_ROSPEC with a TagReportContentSelector enabling AntennaID, PeakRSSI and
            # FirstSeenTimestampUTC, ENABLE_ROSPEC, START_ROSPEC; then for each RO_ACCESS_REPORT:
            #   yield RfidReads(header=Header(stamp=<report time>, frame_id="base_link"),
            #                   reads=[RfidRead(epc=<EPC-96 hex>, antenna=<AntennaID>,
            #                                   rssi_dbm=<PeakRSSI>, t=<FirstSeenTimestampUTC in s>)])
        def close(self) -> None: ...       # STOP_ROSPEC, CLOSE_CONNECTION

The paper's Keonn AdvanReader speaks Keonn's own protocol; its adapter is another class of the same shape.
The locator needs nothing else from a source; everything about the reader's layout (antenna ports and
poses, its read-cycle rate) is in the locator's config.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Protocol

from components.rfid_locator.csvfile import csv_rows
from mmr.messages import Header, RfidRead, RfidReads

READ_COLUMNS = ("t", "epc", "antenna", "rssi_dbm")


class SourceError(ValueError):
    """A source that cannot produce reads (the message names the file or device and what is wrong)."""


class ReadSource(Protocol):
    """Yields a reader's reads, one `RfidReads` per read cycle, in time order."""

    def reads(self) -> Iterator[RfidReads]: ...

    def close(self) -> None: ...


class CsvReadSource:
    """Recorded reads, one row per read: `t,epc,antenna,rssi_dbm` (seconds, hex, port, dBm), time-ordered.
    Rows with the same `t` form one read cycle. Values are passed on as they are (the locator validates
    them and counts what it rejects), but a row that is not numbers at all is an error naming its line."""

    def __init__(self, path: str | Path, frame_id: str = "base_link") -> None:
        self.path, self.frame_id = Path(path), frame_id
        rows = csv_rows(self.path, READ_COLUMNS, SourceError, ", ".join(READ_COLUMNS))
        self._reads: list[RfidRead] = []
        for line, row in enumerate(rows, start=2):
            try:
                self._reads.append(RfidRead(epc=row["epc"].strip(), antenna=int(row["antenna"]),
                                            rssi_dbm=float(row["rssi_dbm"]), t=float(row["t"])))
            except (TypeError, ValueError) as err:
                raise SourceError(f"{self.path}:{line}: {err}") from None

    def reads(self) -> Iterator[RfidReads]:
        cycle: list[RfidRead] = []
        seq = 0
        for read in [*self._reads, None]:
            if cycle and (read is None or read.t != cycle[0].t):
                seq += 1
                yield RfidReads(header=Header(stamp=_stamp(cycle), frame_id=self.frame_id, seq=seq),
                                reads=cycle)
                cycle = []
            if read is not None:
                cycle.append(read)

    def close(self) -> None:
        self._reads = []


def _stamp(cycle: list[RfidRead]) -> float:
    t = cycle[0].t
    return t if math.isfinite(t) else 0.0


MAX_PAUSE_S = 60.0  # wall seconds: a longer wait between two recorded messages is not waited out


def pump(source: ReadSource, put: Callable[[RfidReads], None], *, speed: float = 0.0,
         stop: threading.Event | None = None, on_gap: Callable[[float, float], None] | None = None) -> int:
    """Passes a source's messages to `put` (a publisher's), paced at `speed` x their own clock
    (0: as fast as possible); returns how many were passed. Stops early when `stop` is set. A wait of
    more than MAX_PAUSE_S (a long idle stretch, or a time typo such as 1e300) is skipped and reported to
    `on_gap(stamp, skipped wall seconds)`. A stamp before the one before it (a second recording
    appended, or the neighbours after a typo) would send everything after it unpaced: the pacing
    restarts there, reported as `on_gap(stamp, -seconds back)`. The messages keep their stamps."""
    n = 0
    t0_wall: float | None = None
    t0_data = previous = -math.inf
    try:
        for msg in source.reads():
            if stop is not None and stop.is_set():
                break
            stamp = msg.header.stamp
            if speed > 0:
                if t0_wall is None or stamp < previous:
                    if t0_wall is not None and on_gap is not None:
                        on_gap(stamp, stamp - previous)
                    t0_wall, t0_data = time.monotonic(), stamp
                delay = (stamp - t0_data) / speed - (time.monotonic() - t0_wall)
                if delay > MAX_PAUSE_S:
                    if on_gap is not None:
                        on_gap(stamp, delay)
                    t0_wall, t0_data, delay = time.monotonic(), stamp, 0.0
                if delay > 0:
                    time.sleep(delay)
            previous = stamp
            put(msg)
            n += 1
    finally:
        source.close()
    return n
