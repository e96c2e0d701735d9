"""Recording every stream of a robot to MCAP, reading it back, and replaying it over Zenoh.

File layout (PyPI `mcap`): one channel per key expression (`topic` = the key, `message_encoding` =
"msgpack": the payloads are exactly the bytes that travelled, `mmr.messages` structs), no schema (the
payloads carry their own `kind` and version). `log_time` is the arrival time at the recorder (ns since
the epoch), `publish_time` the perception time carried by the message (`header.stamp`, ns), so a replay
can be paced by perception time and still keep the recorded arrival order.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable, Sized
from dataclasses import dataclass
from pathlib import Path

import msgspec

from mmr import messages as m

ENCODING = "msgpack"


class _Stamp(msgspec.Struct):
    header: m.Header | None = None
    t: float | None = None


_stamp_decoder = msgspec.msgpack.Decoder(_Stamp)


def stamp_of(payload: bytes) -> float | None:
    """The perception time of an encoded message (header.stamp), without decoding its arrays."""
    try:
        s = _stamp_decoder.decode(payload)
    except msgspec.DecodeError:
        return None
    if s.header is not None:
        return s.header.stamp
    return None


@dataclass(frozen=True)
class Record:
    log_ns: int  # arrival, wall clock
    key: str
    payload: bytes

    @property
    def stamp(self) -> float | None:
        return stamp_of(self.payload)


class Recorder:
    """Keeps every sample of the subscribed keys in memory (the callback only appends), in arrival order."""

    def __init__(self) -> None:
        self.records: list[Record] = []
        self._lock = threading.Lock()

    def callback(self, sample: object) -> None:
        rec = Record(time.time_ns(), str(sample.key_expr), sample.payload.to_bytes())  # type: ignore[attr-defined]
        with self._lock:
            self.records.append(rec)

    def snapshot(self) -> list[Record]:
        with self._lock:
            return list(self.records)

    def write_mcap(self, path: str | Path, records: Iterable[Record] | None = None) -> int:
        return write_mcap(path, self.snapshot() if records is None else records)


def write_mcap(path: str | Path, records: Iterable[Record]) -> int:
    """Writes records to an MCAP file; returns how many."""
    from mcap.writer import Writer

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = 0
    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="", library="mmr")
        channels: dict[str, int] = {}
        for r in records:
            ch = channels.get(r.key)
            if ch is None:
                ch = channels[r.key] = w.register_channel(topic=r.key, message_encoding=ENCODING, schema_id=0)
            stamp = stamp_of(r.payload)
            pub = int(stamp * 1e9) if stamp is not None and stamp >= 0 else r.log_ns
            w.add_message(channel_id=ch, log_time=r.log_ns, data=r.payload, publish_time=pub)
            n += 1
        w.finish()
    return n


class RecordingError(ValueError):
    """An MCAP file that cannot be read: missing, truncated, or damaged (its checksums disagree)."""


def read_mcap(path: str | Path) -> list[Record]:
    """The records of an MCAP file written by `write_mcap`, in recorded (arrival) order. Its chunks'
    checksums are checked, so a damaged recording is an error rather than silently different data.

    Raises:
        RecordingError: naming the file and what is wrong with it.
    """
    from mcap.exceptions import InvalidMagic
    from mcap.reader import make_reader

    try:
        with Path(path).open("rb") as f:
            reader = make_reader(f, validate_crcs=True)
            return [Record(message.log_time, channel.topic, bytes(message.data))
                    for _schema, channel, message in reader.iter_messages(log_time_order=True)]
    except OSError as err:
        if isinstance(err, FileNotFoundError | IsADirectoryError | PermissionError):
            raise RecordingError(f"{path}: cannot read: {err.strerror or err}") from err
        raise RecordingError(f"{path}: not a readable MCAP file (truncated? {err})") from err
    except InvalidMagic as err:  # not one at all (a TOML, a ROS 1 bag, ...)
        raise RecordingError(f"{path}: not an MCAP file (it does not start as one)") from err
    except Exception as err:  # the mcap reader's and its decompressors' errors: the file is damaged
        detail = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
        raise RecordingError(f"{path}: a damaged MCAP file ({detail})") from err


def recorded_parameters(records: Iterable[Record], component: str) -> dict[str, str]:
    """The flattened config (`{"table.key": "value"}`) a component ran with, as its last recorded heartbeat
    on `<robot>/status/<component>` gives it; {} when the recording has none."""
    found: dict[str, str] = {}
    for r in records:
        if r.key.endswith(f"/status/{component}"):
            try:
                found = dict(m.decode(r.payload, m.ComponentStatus).parameters)
            except m.MessageError:
                continue
    return found


def recorded_scenario(records: Iterable[Record]) -> str | None:
    """The name of the scenario whose ground truth a recording holds (None: none, or a recording made
    before the ground truth said it)."""
    for r in records:
        if r.key.endswith("/sim/ground_truth"):
            try:
                return m.decode(r.payload, m.GroundTruth).scenario or None
            except m.MessageError:
                continue
    return None


def recorded_duration(records: Iterable[Record]) -> float | None:
    """The seconds of simulation a recording covers: its last ground truth's stamp plus one ground-truth
    period (the simulator stamps 0, 1/rate, ...), or None without ground truth."""
    stamps = sorted(s for r in records if r.key.endswith("/sim/ground_truth") and (s := r.stamp) is not None)
    if not stamps:
        return None
    period = stamps[-1] - stamps[-2] if len(stamps) > 1 else 0.0
    return stamps[-1] + period


STREAMS = {
    # what each replay mode publishes: the raw data (components recompute everything), the generators'
    # objects (only the MPI recomputes), or everything that was recorded
    "raw": ("/sensors/", "/odom", "/sim/ground_truth"),
    "objects": ("/objects/", "/odom", "/sim/ground_truth"),  # odometry: the MPI's clock
    "all": ("",),
}


def select(records: Iterable[Record], mode: str) -> list[Record]:
    if mode not in STREAMS:
        raise ValueError(f"replay streams {mode!r}: expected one of {sorted(STREAMS)}")
    parts = STREAMS[mode]
    out = []
    for r in records:
        k = "/" + r.key.split("/", 1)[1] if "/" in r.key else r.key
        if any(k.startswith(p) or (p and k == p.rstrip("/")) for p in parts):
            out.append(r)
    return out


def replay(records: Iterable[Record], publish: Callable[[str, bytes], None], *, speed: float = 1.0,
           stop: threading.Event | None = None, progress: Callable[[int, int], None] | None = None) -> int:
    """Publishes records in their recorded order, paced by their arrival times (`speed` x; 0 = at once).
    `records` may be a stream (a bag read as it is played); `progress(i, n)` gets n = 0 then. Returns
    how many were published."""
    stop = stop or threading.Event()
    total = len(records) if isinstance(records, Sized) else 0
    t0: int | None = None
    start = time.monotonic()
    published = 0
    for r in records:
        if stop.is_set():
            return published
        t0 = r.log_ns if t0 is None else t0
        if speed > 0:
            wait = start + (r.log_ns - t0) / 1e9 / speed - time.monotonic()
            if wait > 0 and stop.wait(wait):
                return published
        publish(r.key, r.payload)
        published += 1
        if progress is not None:
            progress(published, total)
    return published
