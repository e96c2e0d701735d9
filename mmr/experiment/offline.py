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


def consistent(replayed: list[tuple], offline: list[tuple]) -> str | None:
    """None when the events of an MPI component are those of the core fed the same inputs, allowing
    for the component's folding of repeated updates within a burst (an object's latest state replaces
    its earlier ones: a "created" then "updated" is published as one "created" with the latest state);
    otherwise what differs. Checks: the same removals, and every published state is a state the core
    produced for that object, in the core's order."""
    removed_r = [e for e in replayed if e[0] == "removed"]
    removed_o = [e for e in offline if e[0] == "removed"]
    if sorted(removed_r) != sorted(removed_o):
        return f"removals differ: {sorted(removed_r)[:5]} vs {sorted(removed_o)[:5]}"
    positions: dict[tuple, list[int]] = {}
    for i, e in enumerate(offline):
        if e[0] != "removed":
            positions.setdefault(e[1:], []).append(i)
    last = -1
    for e in replayed:
        if e[0] == "removed":
            continue
        after = [i for i in positions.get(e[1:], []) if i > last]
        if not after:
            return f"state {e} was never produced by the core after event {last}"
        last = after[0]
    final_r = {e[1]: e[1:] for e in replayed if e[0] != "removed"}
    final_o = {e[1]: e[1:] for e in offline if e[0] != "removed"}
    if final_r != final_o:
        diff = [u for u in final_o if final_r.get(u) != final_o[u]]
        return f"final states differ for uids {diff[:5]}"
    return None
