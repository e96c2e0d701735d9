"""Fusing a recording offline: the recorded objects (and the odometry clock) through the fusion core in
recorded order, with the settings of an MPI config, some of them replaced if you like (`mmr experiment
paper --from-recording F --fusion KEY=VALUE` scores a recorded run again under other fusion settings).
Because the MPI runs on perception time, this gives exactly what an MPI component outputs when the same
inputs reach it in the same order (`mmr replay --streams objects`), which the tests check."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import msgspec
import tomllib

from mmr import messages as m
from mmr.config import flatten, key_values, load
from mmr.experiment.recording import Record

if TYPE_CHECKING:
    from mpi.component import MpiConfig
    from mpi.settings import FusionSettings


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


def fusion_overrides(settings: Iterable[str]) -> dict[str, Any]:
    """``KEY=VALUE`` strings (TOML values: ``confirm_inputs=3``, ``match="best"``) as a [fusion] table."""
    return key_values(settings, "--fusion", "confirm_inputs=3")


def load_mpi_config(mpi_config: str | Path, overrides: Mapping[str, Any] | None = None, *,
                    settings: Mapping[str, Any] | None = None,
                    fusion: FusionSettings | None = None) -> MpiConfig:
    """An MPI config file (with `settings` laid over it: a deployment entry's --set), its [fusion] as
    `with_fusion` makes it; unknown or bad settings raise `mpi.InvalidSettings` naming them."""
    from mpi.component import MpiConfig

    cfg = load(mpi_config, MpiConfig, settings, why="the deployment entry's --set")
    return with_fusion(cfg, overrides, fusion=fusion, where=str(mpi_config))


def with_fusion(cfg: MpiConfig, overrides: Mapping[str, Any] | None = None, *,
                fusion: FusionSettings | None = None, where: str = "the config") -> MpiConfig:
    """`cfg` with its [fusion] replaced by `fusion` (e.g. a recording's), then some of its settings by
    `overrides` (--fusion; `where` names the config in errors)."""
    from mpi.settings import settings_from_mapping

    if fusion is not None:
        cfg = msgspec.structs.replace(cfg, fusion=fusion)
    if overrides:
        table = {**msgspec.structs.asdict(cfg.fusion), **overrides}
        cfg = msgspec.structs.replace(cfg, fusion=settings_from_mapping(
            table, where=f"--fusion (over the [fusion] of {where})"))
    return cfg


def recorded_fusion(parameters: Mapping[str, str]) -> FusionSettings | None:
    """The [fusion] settings a recorded MPI ran with, from its heartbeat's flattened parameters
    (`recording.recorded_parameters(records, "mpi")`); None when there are none.

    Raises:
        mpi.InvalidSettings: the recorded settings are not valid here (a recording of another version).
    """
    from mpi.settings import settings_from_mapping

    table: dict[str, Any] = {}
    for key, text in parameters.items():
        if not key.startswith("fusion."):
            continue
        *path, leaf = key.split(".")[1:]
        node = table
        for part in path:
            node = node.setdefault(part, {})
        node[leaf] = _parameter_value(text)
    return settings_from_mapping(table, where="the recording's MPI [fusion]") if table else None


def _parameter_value(text: str) -> Any:
    """A flattened parameter (`str()` of a builtin) as the builtin again: numbers (inf too), booleans and
    lists read as TOML; anything else (a string setting such as match = first) stays the string."""
    try:
        return tomllib.loads(f"v = {_PYTHON_TO_TOML.get(text, text)}")["v"]
    except tomllib.TOMLDecodeError:
        return text


_PYTHON_TO_TOML = {"True": "true", "False": "false"}


def fusion_differences(settings: FusionSettings, other: FusionSettings) -> list[str]:
    """`key=value (here value)` for each [fusion] setting in which `settings` differs from `other`."""
    mine, theirs = flatten(settings), flatten(other)
    return [f"{key}={mine.get(key, '(default)')} (here {theirs.get(key, '(default)')})"
            for key in sorted({*mine, *theirs}) if mine.get(key) != theirs.get(key)]


def leave_out(records: Iterable[Record], sensors: list[str]) -> tuple[list[Record], list[str]]:
    """An ablation of a recorded run: the records without the objects of the generators that `sensors`
    (entry names or the paper's column names) leave out, and those generators' columns."""
    from mmr.experiment.runner import COLUMNS, generator_wanted

    kept: list[Record] = []
    left: set[str] = set()
    for r in records:
        generator = r.key.rsplit("/", 1)[-1]
        if "/objects/" in r.key and not generator_wanted(generator, sensors):
            left.add(COLUMNS.get(generator.lower(), generator))
        else:
            kept.append(r)
    return kept, sorted(left)


def refuse(records: Iterable[Record], cfg: MpiConfig, skipped: Counter[str] | None = None) -> list[Record]:
    """The records with the MPI's output (its events and fused sets) replaced by the fusion core's, fed
    the recorded objects in recorded order and ticked on the recorded odometry, with `cfg`'s settings.
    A fused set and the events follow each objects message, as the component publishes them.
    `skipped` counts, per key, the messages the MPI would have rejected (undecodable, another frame)."""
    skipped = Counter() if skipped is None else skipped
    from mpi import Integrator, InvalidObject
    from mpi.component import event_to_msg, fused_to_msg, settled_stamp

    integrator = Integrator.from_settings(cfg.fusion)
    robot = cfg.component.robot
    events_key = f"{robot}/{cfg.mpi.events_key}"
    set_key = f"{robot}/{cfg.mpi.objects_key}"
    frame = cfg.mpi.frame
    out: list[Record] = []
    stamp = 0.0
    inputs = 0

    def publish(log_ns: int, events: list) -> None:
        msgs = [event_to_msg(e) for e in events]
        header = m.Header(stamp=stamp, frame_id=frame, seq=inputs)
        if msgs:
            out.append(Record(log_ns, events_key, m.encode(
                m.FusedEvents(header=header, iteration=integrator.iteration, events=msgs))))
        out.append(Record(log_ns, set_key, m.encode(m.FusedSet(
            header=header, iteration=integrator.iteration,
            objects=[fused_to_msg(o) for o in integrator.objects]))))

    for r in records:
        if r.key in (events_key, set_key):
            continue
        out.append(r)
        if "/objects/" in r.key:
            try:
                msg = m.decode(r.payload, m.DetectedObjects)
            except m.MessageError:
                skipped[r.key] += 1
                continue
            if msg.header.frame_id != frame:
                skipped[r.key] += 1
                continue
            events = []
            for o in msg.objects:
                inputs += 1
                try:
                    integrator.process(o)
                except InvalidObject:
                    continue
                stamp = max(stamp, o.t)
                events += integrator.events
            publish(r.log_ns, events)
        elif r.key.endswith("/" + cfg.mpi.clock_key) and cfg.mpi.clock == "odom":
            try:
                now = m.decode(r.payload, m.Odometry).header.stamp
            except m.MessageError:
                skipped[r.key] += 1
                continue
            if not math.isfinite(now):
                skipped[r.key] += 1
                continue
            integrator.tick(now)
            stamp = settled_stamp(stamp, now, integrator)
            if integrator.events:
                publish(r.log_ns, integrator.events)
    return out


def fuse_offline(records: Iterable[Record], mpi_config: str | Path) -> list[tuple]:
    """Event signatures of the fusion core fed the records' objects (and ticked on their odometry)."""
    return events_of(refuse(records, load_mpi_config(mpi_config)))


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
