"""The locator's worker, without transport: reads and odometry in, detected persons out.

Reads are validated (a bad one is rejected with a reason and counted; the rest go on), grouped per EPC
into windows of `window.window_s` seconds of perception time, and each closed window is located on the
grid, put in the fixed frame with the robot's pose at the window's last read, and mapped to a person by
its EPC. A window closes when a reads message stamped at or after its end arrives, when odometry is
stamped `close_delay_s` after its end (the reader is silent while no tag is in range), or on `flush`.
Odometry and reads travel on separate streams: a closed window whose odometry has not arrived yet waits
for it (until the reads' clock is `close_delay_s + odom_max_age_s` past it).

    worker = RfidWorker(config)
    worker.on_odometry(odom)
    for out in worker.on_reads(reads_msg): publish(out)   # DetectedObjects
    for out in worker.on_odometry(odom): publish(out)
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

from components.rfid_locator.locator import GridLocator, summarise
from components.rfid_locator.model import ReaderModel
from components.rfid_locator.settings import RfidLocatorConfig, is_hex_epc, normalise_epc
from mmr.component import WorkerInput
from mmr.messages import DetectedObjects, Header, ObjectMsg, Odometry, RfidRead, RfidReads
from mmr.odometry import OdometryError, PoseHistory

MAX_UNKNOWN_EPCS = 10_000  # distinct unknown EPCs remembered for the report (a warehouse has many)
MAX_WAITING_WINDOWS = 1000  # closed windows waiting for odometry; beyond, they are rejected at once


@dataclass
class _Window:
    start: float
    reads: list[RfidRead] = field(default_factory=list)

    @property
    def last_t(self) -> float:
        """The newest read's time: the window's estimate is stamped with it."""
        return max(r.t for r in self.reads)


class RfidWorker:
    """Validates reads, windows them per EPC, locates, identifies; counts everything it drops."""

    def __init__(self, config: RfidLocatorConfig, *,
                 on_reject: Callable[[str, str], None] | None = None) -> None:
        """Args:
            config: the validated config.
            on_reject: called with (reason, detail) for each rejected input (the component's counter):
                a message of several reads may be rejected in part, so rejections are reported, not
                raised. What else happened is counted in `counts`, as in the other workers.
        """
        self.config = config
        self._on_reject = on_reject
        self.model = ReaderModel(config.reader.antennas, config.path_loss)
        self.locator = GridLocator(self.model, config.grid)
        self.counts: Counter[str] = Counter()
        self.poses = PoseHistory(config.output.frame, config.output.odom_max_age_s,
                                 on_reset=lambda: self._count("odom_clock_resets"))
        self.people = {normalise_epc(epc): pid for epc, pid in config.people.items()}
        self.rejected: Counter[str] = Counter()
        self.unknown_epcs: dict[str, int] = {}  # EPC -> reads seen, for the status report
        self.errors: list[str] = []  # the latest rejection messages (a few), for logs
        self._windows: dict[str, _Window] = {}
        self._waiting: list[tuple[str, _Window]] = []  # closed windows waiting for their odometry
        self._closed_until: dict[str, float] = {}
        self._last_t: dict[tuple[str, int], float] = {}
        self._last_stamp = -math.inf
        self._seq = 0
        self._antennas = set(self.model.antenna_ids)

    # --- inputs -----------------------------------------------------------------------------------

    def inputs(self) -> list[WorkerInput]:
        return [WorkerInput(f"sensors/rfid/{self.config.reader.name}", RfidReads, self.on_reads),
                WorkerInput("odom", Odometry, self.on_odometry)]

    def on_odometry(self, odom: Odometry) -> list[DetectedObjects]:
        """Takes one pose; returns the objects of windows that odometry's clock has closed (maybe none).

        Odometry is the robot's steady clock: a window closes `window.close_delay_s` after its end even
        when the reader goes quiet (a reader reports nothing while no tag is in range).
        """
        self._count("odometry", 1)
        try:
            self.poses.add(odom)
        except OdometryError as err:
            self._reject(err.reason, str(err))
            return []
        out = self._retry_waiting(final=False)
        out += self._close_due(odom.header.stamp - self.config.window.close_delay_s)
        return self._message(out)

    def on_reads(self, msg: RfidReads) -> list[DetectedObjects]:
        """Takes one message of reads; returns the objects of the windows it closed (maybe none)."""
        self._count("messages", 1)
        stamp = msg.header.stamp
        if not math.isfinite(stamp):
            self._count("messages_rejected", 1)
            self._reject("time_not_finite", f"reads message stamped {stamp}")
            return []
        if stamp < self._last_stamp:
            if stamp >= self._last_stamp - self.config.window.clock_reset_s:
                self._count("messages_rejected", 1)
                self._reject("time_backwards", f"reads message at t={stamp} after t={self._last_stamp}")
                return []
            self._restart_clock()
        self._last_stamp = stamp
        out: list[ObjectMsg] = []
        for read in msg.reads:
            self._count("reads", 1)
            epc = self._check(read, stamp)
            if epc is None:
                continue
            self._count("reads_accepted", 1)
            window = self._windows.get(epc)
            if window is not None and read.t >= window.start + self.config.window.window_s:
                out.extend(self._close(epc))
                window = None
            if window is None:
                window = self._windows[epc] = _Window(start=read.t)
            window.reads.append(read)
        out.extend(self._close_due(stamp))
        if self._waiting:
            patience = self.config.window.close_delay_s + self.config.output.odom_max_age_s
            out.extend(self._retry_waiting(False, stamp - patience))
        return self._message(out)

    def _restart_clock(self) -> None:
        """Forgets every time seen so far (open windows included): the reads' clock has started again."""
        self._count("clock_resets", 1)
        self._windows.clear()
        self._waiting.clear()
        self._closed_until.clear()
        self._last_t.clear()

    def flush(self) -> list[DetectedObjects]:
        """Closes every open window (at the end of a stream, or after `idle_flush_s` without reads)."""
        out: list[ObjectMsg] = []
        for epc in list(self._windows):
            out.extend(self._close(epc))
        out += self._retry_waiting(final=True)
        return self._message(out)

    # --- status -----------------------------------------------------------------------------------

    def parameters(self) -> dict[str, str]:
        unknown = sorted(self.unknown_epcs, key=lambda e: -self.unknown_epcs[e])[:10]
        return {"window_s": str(self.config.window.window_s), "antennas": str(sorted(self._antennas)),
                "people": str(len(self.people)), "unknown_epcs": ",".join(unknown)}

    # --- internals --------------------------------------------------------------------------------

    def _close_due(self, clock: float) -> list[ObjectMsg]:
        """Closes the windows that end at or before `clock`."""
        out: list[ObjectMsg] = []
        for epc in [e for e, w in self._windows.items() if clock >= w.start + self.config.window.window_s]:
            out.extend(self._close(epc))
        return out

    def _reject(self, reason: str, message: str) -> None:
        self.rejected[reason] += 1
        self.errors.append(f"{reason}: {message}")
        del self.errors[:-20]
        if self._on_reject is not None:
            self._on_reject(reason, message)

    def _count(self, name: str, n: int = 1) -> None:
        self.counts[name] += n

    def _check(self, read: RfidRead, stamp: float) -> str | None:
        """The read's normalised EPC, or None after counting why it is rejected."""
        w = self.config.window
        epc = normalise_epc(read.epc)
        if not is_hex_epc(epc):
            self._reject("bad_epc", f"EPC {read.epc!r} is not hexadecimal")
            return None
        if read.antenna not in self._antennas:
            self._reject("unknown_antenna", f"read of {epc} on antenna {read.antenna} (configured: "
                                            f"{sorted(self._antennas)})")
            return None
        if not math.isfinite(read.rssi_dbm):
            self._reject("rssi_not_finite", f"read of {epc} on antenna {read.antenna}: RSSI {read.rssi_dbm}")
            return None
        if not w.rssi_min_dbm <= read.rssi_dbm <= w.rssi_max_dbm:
            self._reject("rssi_out_of_range", f"read of {epc}: RSSI {read.rssi_dbm} dBm outside "
                                              f"[{w.rssi_min_dbm}, {w.rssi_max_dbm}]")
            return None
        if not math.isfinite(read.t):
            self._reject("time_not_finite", f"read of {epc} stamped {read.t}")
            return None
        if abs(read.t - stamp) > w.max_clock_skew_s:
            self._reject("time_skew", f"read of {epc} at t={read.t} in a message stamped {stamp}")
            return None
        key = (epc, read.antenna)
        last = self._last_t.get(key, -math.inf)
        if read.t < last:
            self._reject("time_backwards", f"read of {epc} on antenna {read.antenna} at t={read.t} "
                                           f"after t={last}")
            return None
        closed = self._closed_until.get(epc, -math.inf)
        if read.t < closed:
            self._reject("late_read", f"read of {epc} at t={read.t} arrived after its window closed "
                                      f"(until t={closed}); raise [window] close_delay_s?")
            return None
        if epc not in self.people:
            if epc in self.unknown_epcs:
                self.unknown_epcs[epc] += 1
            elif len(self.unknown_epcs) < MAX_UNKNOWN_EPCS:
                self.unknown_epcs[epc] = 1
                self._count("unknown_epcs", 1)  # distinct EPCs (the first MAX_UNKNOWN_EPCS)
            self._reject("unknown_epc", f"EPC {epc} is not in [people]")
            return None
        self._last_t[key] = read.t
        return epc

    def _close(self, epc: str) -> list[ObjectMsg]:
        window = self._windows.pop(epc)
        end = window.start + self.config.window.window_s
        self._closed_until[epc] = max(end, window.last_t)
        self._count("windows", 1)
        if len(window.reads) < self.config.window.min_reads:
            self._reject("too_few_reads", f"{epc}: {len(window.reads)} read(s) in the window at "
                                          f"t={window.start}")
            return []
        return self._emit(epc, window, final=False)

    def _emit(self, epc: str, window: _Window, *, final: bool) -> list[ObjectMsg]:
        """Locates a closed window; one whose odometry has not arrived yet waits for it (not `final`)."""
        t = window.last_t
        out = self.config.output
        pose = self.poses.at(t)
        if pose is None and out.require_odometry:
            # odometry and reads travel separately: wait while odometry has not reached t yet
            if not final and self.poses.latest_t < t and len(self._waiting) < MAX_WAITING_WINDOWS:
                self._waiting.append((epc, window))
                return []
            self._reject("no_odometry", f"{epc}: no odometry within {out.odom_max_age_s} s of t={t}")
            return []
        est = self.locator.locate(summarise([(r.antenna, r.rssi_dbm) for r in window.reads]),
                                  self.locator.attempts(self.config.window.window_s), pose or (0.0, 0.0, 0.0))
        if est is None:
            return []
        if max(est.fx_err, est.fy_err) > out.max_pose_err_m:
            self._reject("too_uncertain", f"{epc}: error ({est.fx_err:.2f}, {est.fy_err:.2f}) m above "
                                          f"{out.max_pose_err_m} m")
            return []
        self._count("located", 1)
        self._count(f"located_{est.antennas_seen}_antennas", 1)
        z, z_err = (out.tag_height_m, out.tag_height_err_m) if out.tag_height_m >= 0 else (0.0, -1.0)
        return [ObjectMsg(id=self.people[epc], c_id=out.c_id, type=out.type, c_type=out.c_type,
                          pose=(est.fx, est.fy, z, 0.0, 0.0, 0.0),
                          pose_err=(est.fx_err, est.fy_err, z_err, -1.0, -1.0, -1.0),
                          t=t, source=out.generator)]

    def _retry_waiting(self, final: bool, give_up_before: float = -math.inf) -> list[ObjectMsg]:
        """Windows that waited for odometry: located once it has passed their time; at `final`, or for
        windows older than `give_up_before`, counted as "no_odometry" if it still has not."""
        out: list[ObjectMsg] = []
        waiting, self._waiting = self._waiting, []
        for epc, window in waiting:
            t = window.last_t
            if final or t < give_up_before or self.poses.latest_t >= t:
                out.extend(self._emit(epc, window, final=True))
            else:
                self._waiting.append((epc, window))
        return out

    def _message(self, objects: list[ObjectMsg]) -> list[DetectedObjects]:
        if not objects:
            return []
        self._seq += 1
        stamp = max(o.t for o in objects)
        self._count("objects", len(objects))
        return [DetectedObjects(header=Header(stamp=stamp, frame_id=self.config.output.frame, seq=self._seq),
                                objects=objects)]
