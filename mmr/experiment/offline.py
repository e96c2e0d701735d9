"""Fusing a recording offline: the recorded objects (and the odometry clock) through the fusion core in
recorded order, with the settings of an MPI config. Because the MPI runs on perception time, this gives
exactly what an MPI component outputs when the same inputs reach it in the same order (`mmr replay
--streams objects`), which the tests check."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from mmr import messages as m
from mmr.config import load
from mmr.experiment.recording import Record


def event_signature(e: m.FusedEvent) -> tuple:
    """What an event says, rounded (for comparing runs)."""
    o = e.object
    if o is None:
        return (e.kind, e.uid)
    return (e.kind, e.uid, o.id, o.type, round(o.c_id, 6), round(o.c_type, 6),
            tuple(round(v, 6) for v in o.pose[:3]), round(o.t, 6))


def events_of(records: Iterable[Record]) -> list[tuple]:
    """The signatures of every FusedEvent in a stream of records, in order."""
    out = []
    for r in records:
        if r.key.endswith("/mpi/events"):
            out += [event_signature(e) for e in m.decode(r.payload, m.FusedEvents).events]
    return out


def fuse_offline(records: Iterable[Record], mpi_config: str | Path) -> list[tuple]:
    """Event signatures of the fusion core fed the records' objects (and ticked on their odometry)."""
    from mpi import Integrator, InvalidObject
    from mpi.component import MpiConfig, fused_to_msg

    cfg = load(mpi_config, MpiConfig)
    integrator = Integrator.from_settings(cfg.fusion)
    out: list[tuple] = []

    def take() -> None:
        for e in integrator.events:
            if e.kind == "removed":
                out.append(("removed", e.uid))
            else:
                ev = m.FusedEvent(kind=e.kind, uid=e.uid, object=fused_to_msg(e.object))  # type: ignore[arg-type]
                out.append(event_signature(ev))

    for r in records:
        if "/objects/" in r.key:
            msg = m.decode(r.payload, m.DetectedObjects)
            if msg.header.frame_id != cfg.mpi.frame:
                continue
            for o in msg.objects:
                try:
                    integrator.process(o)
                except InvalidObject:
                    continue
                take()
        elif r.key.endswith("/" + cfg.mpi.clock_key) and cfg.mpi.clock == "odom":
            integrator.tick(m.decode(r.payload, m.Odometry).header.stamp)
            take()
    return out
