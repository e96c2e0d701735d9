"""Scores a run against ground truth: the paper's tables (Table 1/2), CLEAR MOT and identity metrics.

Inputs are the decoded streams of one run (live or replayed): every generator's `DetectedObjects`, the
MPI's `FusedSet`s and `FusedEvents`, and the simulator's `GroundTruth`.

**Attribution** (which ground-truth object an output is about): an output at time t is attributed to the
nearest ground-truth object, at t (linear interpolation between ground-truth messages), among those of
the output's type (all types if its type is `unknown`), measured in the horizontal plane (x, y), if that
object is within `gate` metres; otherwise to nothing. The position error is that horizontal distance.

**The table**, per evaluated ground-truth object g (the scenario's `track = true` objects: the person and
the chair) and per source column (each generator, mapped to the paper's names, and `Fused`):
- `id_count`, `id_conf_mean`: outputs attributed to g that carry g's id, and their mean C_id;
- `type_count`, `type_conf_mean`: outputs attributed to g that carry g's type, and their mean C_type;
- `err_mean`, `err_std`: the position error of the outputs attributed to g (metres);
- `fps`: outputs attributed to g per second of the run.
A fused output is an object the MPI created or updated in an iteration (its `FusedEvents`), so a fused
person's rate is the sum of the rates of the inputs that fused into it, as in the paper.

**id_kept**: among the fused outputs attributed to the person, from its first one with the right id on,
the fraction that carry the right id.

**MOT** (motmetrics): frames every `mot_period` seconds of simulation time; ground truth = the evaluated
objects; hypotheses = the objects of the latest fused set at that time whose type is an evaluated type,
with their uids as track ids, except those attributed to another, non-evaluated object (a chair that is
not the evaluated one is not a false positive); a hypothesis matches a ground-truth object of its type
within `gate` metres.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from mmr import messages as m

UNKNOWN = "unknown"
FUSED = "Fused"


@dataclass(frozen=True)
class Output:
    """One output of one source: a detected object, or a fused object created/updated by the MPI."""

    source: str  # the column: a generator's paper name, or "Fused"
    t: float
    id: str
    c_id: float
    type: str
    c_type: float
    x: float
    y: float
    err_x: float = -1.0
    err_y: float = -1.0
    uid: int = -1


class GroundTruthTracks:
    """Ground-truth positions of every object, interpolated in time."""

    def __init__(self, messages: Iterable[m.GroundTruth]) -> None:
        msgs = sorted(messages, key=lambda g: g.header.stamp)
        if not msgs:
            raise ValueError("no ground truth received (is the simulator's sim/ground_truth stream on?)")
        first = msgs[0]
        self.names = [o.name for o in first.objects]
        self.types = [o.type for o in first.objects]
        self.ids = [o.id for o in first.objects]
        self.t = np.array([g.header.stamp for g in msgs])
        index = {n: i for i, n in enumerate(self.names)}
        self.xy = np.full((len(msgs), len(self.names), 2), np.nan)
        for k, g in enumerate(msgs):
            for o in g.objects:
                i = index.get(o.name)
                if i is not None:
                    self.xy[k, i] = o.pose[:2]

    def index(self, name: str) -> int:
        return self.names.index(name)

    def at(self, t: float) -> np.ndarray:
        """(objects, 2) positions at time t (clamped to the recorded interval)."""
        k = int(np.searchsorted(self.t, t))
        if k <= 0:
            return self.xy[0]
        if k >= len(self.t):
            return self.xy[-1]
        t0, t1 = self.t[k - 1], self.t[k]
        f = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
        return self.xy[k - 1] + f * (self.xy[k] - self.xy[k - 1])

    def attribute(self, o: Output, gate: float) -> tuple[int | None, float]:
        """(index of the attributed object or None, horizontal distance to it)."""
        pos = self.at(o.t)
        cand = [i for i, ty in enumerate(self.types) if o.type == UNKNOWN or ty == o.type]
        if not cand:
            return None, math.inf
        d = np.hypot(pos[cand, 0] - o.x, pos[cand, 1] - o.y)
        k = int(np.argmin(d))
        return (cand[k], float(d[k])) if d[k] <= gate else (None, float(d[k]))


@dataclass
class RunData:
    """The decoded streams of one run."""

    ground_truth: list[m.GroundTruth] = field(default_factory=list)
    detections: list[tuple[str, m.DetectedObjects]] = field(default_factory=list)  # (generator, msg)
    fused_sets: list[m.FusedSet] = field(default_factory=list)
    fused_events: list[m.FusedEvents] = field(default_factory=list)

    def add(self, key: str, msg: object) -> None:
        if isinstance(msg, m.GroundTruth):
            self.ground_truth.append(msg)
        elif isinstance(msg, m.DetectedObjects):
            self.detections.append((key.rsplit("/", 1)[-1], msg))
        elif isinstance(msg, m.FusedSet):
            self.fused_sets.append(msg)
        elif isinstance(msg, m.FusedEvents):
            self.fused_events.append(msg)

    @property
    def inputs(self) -> int:
        return sum(len(d.objects) for _, d in self.detections)


def _output(source: str, o: m.ObjectMsg, uid: int = -1) -> Output:
    return Output(source=source, t=o.t, id=o.id, c_id=o.c_id, type=o.type, c_type=o.c_type,
                  x=o.pose[0], y=o.pose[1], err_x=o.pose_err[0], err_y=o.pose_err[1], uid=uid)


def source_outputs(run: RunData, columns: Mapping[str, str]) -> list[Output]:
    """Every generator's objects, the generator mapped to its column name (unmapped: its own name)."""
    return [_output(columns.get(gen, gen), o) for gen, d in run.detections for o in d.objects]


def fused_outputs(run: RunData) -> list[Output]:
    """The objects created or updated in each MPI iteration, from its events (or, without events, the
    newest object of each fused set)."""
    out: list[Output] = []
    if run.fused_events:
        for ev in sorted(run.fused_events, key=lambda e: e.iteration):
            for e in ev.events:
                if e.kind in ("created", "updated") and e.object is not None:
                    out.append(_output(FUSED, e.object, e.object.uid))
        return out
    for s in sorted(run.fused_sets, key=lambda s: s.iteration):
        if s.objects:
            newest = max(s.objects, key=lambda o: o.t)
            out.append(_output(FUSED, newest, newest.uid))
    return out


def _row(outs: list[tuple[Output, float]], gt_id: str, gt_type: str, duration: float) -> dict[str, object]:
    ids = [o.c_id for o, _ in outs if gt_id != UNKNOWN and o.id == gt_id]
    types = [o.c_type for o, _ in outs if o.type == gt_type]
    errs = np.array([d for _, d in outs])

    def mean(v: list[float]) -> float | None:
        return round(float(np.mean(v)), 4) if v else None

    return {
        "id_count": len(ids), "id_conf_mean": mean(ids),
        "type_count": len(types), "type_conf_mean": mean(types),
        "err_mean": round(float(errs.mean()), 4) if len(errs) else None,
        "err_std": round(float(errs.std()), 4) if len(errs) else None,
        "fps": round(len(outs) / duration, 3) if duration > 0 else 0.0,
    }


@dataclass
class Evaluation:
    tables: dict[str, dict[str, dict[str, object]]]
    id_kept: float | None
    mot: dict[str, float]
    inputs: int
    extra: dict[str, object]
    series: dict[str, object]  # per-output data for plots

    def to_json(self) -> dict[str, object]:
        """The experiment's JSON contract: tables, id_kept, mot, inputs."""
        return {"tables": self.tables, "id_kept": self.id_kept, "mot": self.mot, "inputs": self.inputs}


def evaluate(run: RunData, tracked: Mapping[str, str], columns: Mapping[str, str], *, duration: float,
             gate: float = 1.0, mot_period: float = 0.1, column_order: Iterable[str] = ()) -> Evaluation:
    """Scores a run.

    Args:
        run: the decoded streams.
        tracked: table row ("person", "chair") -> ground-truth object name (the scenario's evaluated ones).
        columns: generator name (the last part of `<robot>/objects/<generator>`) -> column name.
        duration: seconds of simulation the run covered (the rates' denominator).
        gate: metres, the attribution gate.
        mot_period: seconds of simulation between MOT frames.
        column_order: the columns to show even when a source produced nothing (the paper's).
    """
    gt = GroundTruthTracks(run.ground_truth)
    srcs = source_outputs(run, columns)
    fused = fused_outputs(run)
    order = list(dict.fromkeys([*column_order, *(o.source for o in srcs)]))
    order = [c for c in order if c != FUSED] + [FUSED]
    tables: dict[str, dict[str, dict[str, object]]] = {}
    series: dict[str, object] = {"errors": {}, "fused": fused, "gt": gt, "tracked": dict(tracked)}
    attributed: dict[int, list[tuple[Output, float]]] = {}
    for o in [*srcs, *fused]:
        i, d = gt.attribute(o, gate)
        if i is not None:
            attributed.setdefault(i, []).append((o, d))
    for row, name in tracked.items():
        gi = gt.index(name)
        outs = attributed.get(gi, [])
        tables[row] = {c: _row([(o, d) for o, d in outs if o.source == c], gt.ids[gi], gt.types[gi], duration)
                       for c in order}
        series["errors"][row] = outs  # type: ignore[index]
    id_kept = None
    if "person" in tracked:
        gi = gt.index(tracked["person"])
        person = sorted((o for o, _ in attributed.get(gi, []) if o.source == FUSED), key=lambda o: o.t)
        first = next((k for k, o in enumerate(person) if o.id == gt.ids[gi]), None)
        if first is not None:
            after = person[first:]
            id_kept = round(sum(o.id == gt.ids[gi] for o in after) / len(after), 4)
    mot, extra = _mot(run, gt, tracked, gate, mot_period)
    extra["missing_columns"] = [c for c in order if c != FUSED and not any(o.source == c for o in srcs)]
    return Evaluation(tables=tables, id_kept=id_kept, mot=mot, inputs=run.inputs, extra=extra, series=series)


def _mot(run: RunData, gt: GroundTruthTracks, tracked: Mapping[str, str], gate: float,
         period: float) -> tuple[dict[str, float], dict[str, object]]:
    import motmetrics as mm

    sets = sorted(run.fused_sets, key=lambda s: (s.header.stamp, s.iteration))
    stamps = np.array([s.header.stamp for s in sets])
    gt_idx = [gt.index(n) for n in tracked.values()]
    types = {gt.types[i] for i in gt_idx}
    acc = mm.MOTAccumulator(auto_id=True)
    frames = np.arange(gt.t[0], gt.t[-1] + 1e-9, period)
    person_frames = person_ok = 0
    chair_uids: dict[str, set[int]] = {row: set() for row, n in tracked.items() if row != "person"}
    for tau in frames:
        k = int(np.searchsorted(stamps, tau, side="right")) - 1
        objs = sets[k].objects if k >= 0 else []
        pos = gt.at(float(tau))
        hyps = []
        for o in objs:
            if o.type not in types and o.type != UNKNOWN:
                continue
            i, _ = gt.attribute(_output(FUSED, o, o.uid), gate)
            if i is not None and i not in gt_idx:
                continue  # about another, real object that is not evaluated
            hyps.append(o)
        dist = np.full((len(gt_idx), len(hyps)), np.nan)
        for a, gi in enumerate(gt_idx):
            for b, o in enumerate(hyps):
                if o.type in (gt.types[gi], UNKNOWN):
                    d = math.hypot(o.pose[0] - pos[gi, 0], o.pose[1] - pos[gi, 1])
                    if d <= gate:
                        dist[a, b] = d
        acc.update(gt_idx, [o.uid for o in hyps], dist)
        person_frames += 1
        person_ok += sum(o.type == "person" for o in objs) <= 1
        for row, name in tracked.items():
            if row in chair_uids:
                gi = gt.index(name)
                for o in hyps:
                    i, _ = gt.attribute(_output(FUSED, o, o.uid), gate)
                    if i == gi:
                        chair_uids[row].add(o.uid)
    mh = mm.metrics.create()
    summary = mh.compute(acc, metrics=["mota", "motp", "idf1", "num_switches", "num_false_positives",
                                       "num_misses", "num_objects"], name="fused")
    row = summary.loc["fused"]

    def num(v: float) -> float:
        return round(float(v), 4) if math.isfinite(float(v)) else 0.0

    mot = {"MOTA": num(row["mota"]), "MOTP": num(row["motp"]), "IDF1": num(row["idf1"]),
           "num_switches": int(row["num_switches"])}
    extra: dict[str, object] = {
        "mot_frames": len(frames),
        "mot_counts": {k: int(row[k]) for k in ("num_objects", "num_misses", "num_false_positives")},
        "at_most_one_person": round(person_ok / person_frames, 4) if person_frames else None,
        "object_uids": {row: sorted(u) for row, u in chair_uids.items()},
    }
    return mot, extra
