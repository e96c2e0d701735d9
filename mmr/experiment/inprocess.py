"""The paper's experiment in one process, for sweeps of the simulated sensors' models.

    result = run_in_process(ExperimentOptions(scenario="away"), sim={"detector": {"jitter": 0.2}})

The simulator's streams go straight, in simulation-time order, into each sensor component's worker (the
very code the component processes run: `LidarWorker`, `VisionWorker`, `FaceWorker`, `RfidWorker`, with
the configs of the deployment's entries), their objects into the fusion core (`offline.refuse`, as a
re-fused recording), and the result is scored as a live run. There is no transport and no wall clock,
so a run is a function of the scenario and the configs alone (the same seed gives the same tables, and
60 s of scenario take about 15 s). What it does not show is what the running system adds: processes,
queues, arrival order, rates under load. The live run (`runner.run_experiment`) is the experiment; this
answers "what if the detector's boxes jittered twice as much" in seconds, and is tested to agree with it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import msgspec
import tomllib

from mmr import messages as m
from mmr.component import Rejected
from mmr.config import load, load_data
from mmr.experiment.offline import load_mpi_config, refuse
from mmr.experiment.recording import Record
from mmr.experiment.runner import (
    SENSOR_ENTRIES,
    ExperimentOptions,
    ExperimentResult,
    _wanted,
    available_entries,
    evaluate_records,
)

if TYPE_CHECKING:
    from mmr.sim.config import SimConfig


@dataclass
class _Sensor:
    """One sensor entry's worker: which message types it takes (method per type) and where its objects go."""

    name: str
    key: str  # <robot>/objects/<generator>
    handlers: dict[type, Callable[[Any], Any]]
    flush: Callable[[], Any] | None = None
    rejected: int = 0


def _sensor(name: str, config: Path, robot: str) -> _Sensor:
    """The worker of deployment entry `name` (one of SENSOR_ENTRIES) with its config."""
    if name == "lidar":
        from components.lidar_legs_cpp.settings import LidarLegsConfig
        from components.lidar_legs_cpp.worker import LidarWorker

        lidar = LidarWorker(load(config, LidarLegsConfig))
        return _Sensor(name, f"{robot}/objects/{lidar.config.output.generator}",
                       {m.LaserScan: lidar.on_scan, m.Odometry: lidar.on_odometry})
    if name == "vision":
        from components.vision.objects import VisionWorker
        from components.vision.settings import VisionConfig

        vision = VisionWorker(load(config, VisionConfig))
        handlers: dict[type, Callable[[Any], Any]] = {m.Odometry: vision.on_odometry}
        if vision.config.camera.detections:
            handlers[m.Detections2D] = vision.on_detections
        return _Sensor(name, f"{robot}/objects/{vision.config.output.generator}", handlers)
    if name == "faces":
        from components.vision.faces import FaceWorker
        from components.vision.settings import FacesConfig

        faces = FaceWorker(load(config, FacesConfig))
        return _Sensor(name, f"{robot}/objects/{faces.config.output.generator}",
                       {m.FaceIdResult: faces.on_faces, m.Odometry: faces.on_odometry})
    if name == "rfid":
        from components.rfid_locator.settings import RfidLocatorConfig
        from components.rfid_locator.worker import RfidWorker

        rfid = RfidWorker(load(config, RfidLocatorConfig))
        return _Sensor(name, f"{robot}/objects/{rfid.config.output.generator}",
                       {m.RfidReads: rfid.on_reads, m.Odometry: rfid.on_odometry}, flush=rfid.flush)
    raise ValueError(f"no in-process worker for deployment entry {name!r}")


def _outputs(result: Any) -> Iterable[m.DetectedObjects]:
    """A worker's answer (None, one DetectedObjects or a list of them) as a sequence."""
    if result is None:
        return ()
    if isinstance(result, m.DetectedObjects):
        return (result,)
    return result


def merged(table: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """`table` with `overrides` laid over it, nested tables merged key by key."""
    out = dict(table)
    for k, v in overrides.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = merged(out[k], v)
        else:
            out[k] = v
    return out


def load_sim_config(path: Path, scenario: str, duration: float,
                    overrides: Mapping[str, Any] | None = None) -> SimConfig:
    """The simulator's config file with `overrides` (nested tables, e.g. {"detector": {"jitter": 0.2}})
    laid over it, validated as the simulator validates its file: an unknown key is an error naming it."""
    from mmr.sim.config import SimConfig

    text = path.read_text()
    data = merged(tomllib.loads(text), overrides or {})
    data["sim"] = {**data.get("sim", {}), "scenario": scenario, "duration": duration, "speed": 0.0}
    return load_data(data, SimConfig, file=f"{path} (with --sim overrides)" if overrides else str(path),
                     text=text)


def run_in_process(opts: ExperimentOptions, *, sim: Mapping[str, Any] | None = None,
                   fusion: Mapping[str, Any] | None = None, mpi_config: Path | None = None,
                   progress: Callable[[float, float], None] | None = None) -> ExperimentResult:
    """Runs the experiment of `opts` (scenario, duration, sensors, deployment, gate) in this process,
    with the simulator's config replaced by `sim` and the MPI's [fusion] by `fusion`."""
    from mmr.sim.scenario import load_scenario
    from mmr.sim.simulator import Simulator

    duration = opts.duration if opts.duration else load_scenario(opts.scenario).duration
    dep, where, missing = available_entries(opts.deployment)
    if "sim" not in where:
        raise RuntimeError(f"{opts.deployment}: no runnable 'sim' entry ({missing})")
    if "mpi" not in where and mpi_config is None:
        raise RuntimeError(f"{opts.deployment}: no runnable 'mpi' entry ({missing})")
    robot = where["sim"][1].robot
    names = [e.name for e in dep.component if e.name in SENSOR_ENTRIES and e.name in where]
    left_out = [SENSOR_ENTRIES[n] for n in names if not _wanted(n, opts.sensors)]
    sensors = [_sensor(n, where[n][0], robot) for n in names if _wanted(n, opts.sensors)]
    simulator = Simulator(load_sim_config(where["sim"][0], opts.scenario, duration, sim))
    routes: dict[type, list[tuple[_Sensor, Callable[[Any], Any]]]] = {}
    for s in sensors:
        for kind, handler in s.handlers.items():
            routes.setdefault(kind, []).append((s, handler))

    records: list[Record] = []

    def record(key: str, msg: msgspec.Struct) -> None:
        # log_ns orders the records as they were made; there is no arrival time here
        records.append(Record(len(records), key, m.encode(msg)))

    last_progress = -1.0
    for t, key, msg in simulator.events(duration):
        record(f"{robot}/{key}", msg)
        for s, handler in routes.get(type(msg), ()):
            try:
                out = handler(msg)
            except Rejected:
                s.rejected += 1  # as the component counts and drops it
                continue
            for objects in _outputs(out):
                record(s.key, objects)
        if progress is not None and t - last_progress >= 1.0:
            progress(t, duration)
            last_progress = t
    for s in sensors:
        if s.flush is not None:
            for objects in _outputs(s.flush()):
                record(s.key, objects)
    cfg = load_mpi_config(mpi_config or where["mpi"][0], fusion)
    records = refuse(records, cfg)
    ev = evaluate_records(records, opts.scenario, duration, gate=opts.gate, mot_period=opts.mot_period,
                          left_out=left_out)
    ev.extra["rejected_inputs"] = {s.name: s.rejected for s in sensors}
    return ExperimentResult(evaluation=ev, records=records, launched=[s.name for s in sensors],
                            missing=missing, deaths=[], events=[], duration=duration, logs=None)
