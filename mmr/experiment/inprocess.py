"""The paper's experiment in one process, for sweeps of the simulated sensors' models.

    result = run_in_process(ExperimentOptions(scenario="away"), sim={"detector": {"jitter": 0.2}})

The simulator's streams go straight, in simulation-time order, into each sensor component's worker (the
very code the component processes run: `LidarWorker`, `VisionWorker`, `FaceWorker`, `RfidWorker`, with
the configs of the deployment's entries), their objects into the fusion core (`offline.refuse`, as a
re-fused recording), and the result is scored as a live run. There is no transport and no wall clock,
so a run is a function of the scenario and the configs alone (the same seed gives the same tables, and
60 s of scenario take about 10 s). What it does not show is what the running system adds: processes,
queues, arrival order, rates under load. The live run (`runner.run_experiment`) is the experiment; this
answers "what if the detector's boxes jittered twice as much" (`sim`) or "what if the RFID locator
closed its windows twice as often" (`components`) in seconds, and is tested to agree with it.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import msgspec

from mmr import messages as m
from mmr.component import Rejected, outputs
from mmr.config import load, merged
from mmr.deployment import entry_settings
from mmr.experiment.offline import load_mpi_config, refuse
from mmr.experiment.recording import Record
from mmr.experiment.runner import (
    SENSOR_ENTRIES,
    ExperimentOptions,
    ExperimentResult,
    evaluate_records,
    plan,
    wanted,
)

if TYPE_CHECKING:
    from mmr.sim.config import SimConfig


@dataclass
class _Sensor:
    """One sensor entry's worker: the keys (relative to the robot) it subscribes to, each with the
    worker's method, where its objects go, and its rejections by reason (the heartbeat's `rejected`)."""

    name: str
    key: str  # <robot>/objects/<generator>
    handlers: dict[str, Callable[[Any], Any]] = field(default_factory=dict)
    flush: Callable[[], Any] | None = None
    rejected: Counter[str] = field(default_factory=Counter)

    def reject(self, reason: str, _detail: str = "") -> None:
        self.rejected[reason] += 1


def overrides_said(entry: Mapping[str, Any] | None, given: Mapping[str, Any] | None, option: str) -> str:
    """What a config error names as the source of the overrides: the entry's --set args, `option`, both."""
    return " and ".join(w for w, g in (("the entry's --set", entry), (option, given)) if g)


def _sensor(name: str, config: Path, robot: str, overrides: Mapping[str, Any] | None = None, *,
            why: str = "") -> _Sensor:
    """The worker of deployment entry `name` (one of SENSOR_ENTRIES) with its config (`overrides` laid
    over it, `why` naming where they come from), fed the keys its component subscribes (the worker's own
    `inputs()`)."""
    s = _Sensor(name, key="")  # its key once the config is known
    worker: Any
    if name == "lidar":
        from components.lidar_legs_cpp.settings import LidarLegsConfig
        from components.lidar_legs_cpp.worker import LidarWorker

        worker = LidarWorker(load(config, LidarLegsConfig, overrides, why))
    elif name == "vision":
        from components.vision.objects import VisionWorker
        from components.vision.settings import VisionConfig

        c = load(config, VisionConfig, overrides, why)
        # the simulator sends no colour frames, so the SSD network is neither loaded nor needed
        no_frames = msgspec.structs.replace(c.camera, frames=False)
        worker = VisionWorker(msgspec.structs.replace(c, camera=no_frames))
    elif name == "faces":
        from components.vision.faces import FaceWorker
        from components.vision.settings import FacesConfig

        worker = FaceWorker(load(config, FacesConfig, overrides, why))
    elif name == "rfid":
        from components.rfid_locator.settings import RfidLocatorConfig
        from components.rfid_locator.worker import RfidWorker

        worker = RfidWorker(load(config, RfidLocatorConfig, overrides, why),
                            on_reject=s.reject)  # it reports rejections rather than raising them
        s.flush = worker.flush
    else:
        raise ValueError(f"no in-process worker for deployment entry {name!r}")
    s.key = f"{robot}/objects/{worker.config.output.generator}"
    s.handlers = {put.key: put.handle for put in worker.inputs()}
    return s


def load_sim_config(path: Path, scenario: str, duration: float,
                    overrides: Mapping[str, Any] | None = None, *,
                    entry: Mapping[str, Any] | None = None) -> SimConfig:
    """The simulator's config file with `entry` (its deployment entry's --set args) and then `overrides`
    (--sim: nested tables, e.g. {"detector": {"jitter": 0.2}}) laid over it, validated as the simulator
    validates its file: an unknown key is an error naming it. The run's scenario, duration and speed
    replace the entry's; --sim may not give them."""
    from mmr.sim.config import SimConfig

    sim_table = (overrides or {}).get("sim", {})
    if not isinstance(sim_table, Mapping):
        raise ValueError("--sim sim=...: [sim] is a table; give its keys, e.g. --sim sim.start_delay=0")
    given = set(sim_table) & {"scenario", "duration", "speed"}
    if given:
        raise ValueError(f"--sim sim.{sorted(given)[0]}: the run's scenario and duration come from "
                         "--scenario and --duration, and an in-process run has no speed (it runs as fast "
                         "as it can)")
    run = {"sim": {"scenario": scenario, "duration": duration, "speed": 0.0}}
    why = overrides_said(entry, overrides, "--sim overrides")
    return load(path, SimConfig, merged(merged(entry or {}, overrides or {}), run), why=why)


def run_in_process(opts: ExperimentOptions, *, sim: Mapping[str, Any] | None = None,
                   components: Mapping[str, Mapping[str, Any]] | None = None,
                   fusion: Mapping[str, Any] | None = None, mpi_config: Path | None = None,
                   progress: Callable[[float, float], None] | None = None) -> ExperimentResult:
    """Runs the experiment of `opts` (scenario, duration, sensors, deployment, gate) in this process,
    with the simulator's config replaced by `sim`, each sensor entry's by its table in `components`
    (entry name -> nested tables, e.g. {"rfid": {"window": {"window_s": 0.25}}}) and the MPI's [fusion]
    by `fusion`."""
    from mmr.sim.simulator import Simulator

    duration, dep, where, missing, left_out = plan(opts)
    if "mpi" not in where and mpi_config is None:
        raise RuntimeError(f"{opts.deployment}: no runnable 'mpi' entry ({missing})")
    robot = where["sim"][1].robot
    entries = [e.name for e in dep.component
               if e.name in SENSOR_ENTRIES and e.name in where and wanted(e.name, opts.sensors)]
    components = components or {}
    not_tables = [k for k, v in components.items() if not isinstance(v, Mapping)]
    if not_tables:
        raise ValueError(f"--set {not_tables[0]}=...: give ENTRY.TABLE.KEY=VALUE, e.g. "
                         "rfid.window.window_s=0.25")
    unused = sorted(set(components) - set(entries))
    if unused:
        raise ValueError(f"--set {unused[0]}.*: no sensor entry {unused[0]!r} runs here (running: "
                         f"{', '.join(entries) or 'none'}; the simulator's settings are --sim, the MPI's "
                         "--fusion)")
    # each entry's config as its component loads it: the file, then the entry's --set args, then ours
    given = {e.name: entry_settings(e) for e in dep.component}
    # the simulator's config first: a typo there is named before any model loads
    simulator = Simulator(load_sim_config(where["sim"][0], opts.scenario, duration, sim,
                                          entry=given.get("sim")))
    sensors = [_sensor(name, where[name][0], robot, merged(given[name], components.get(name) or {}),
                       why=overrides_said(given[name], components.get(name), f"--set {name}.* overrides"))
               for name in entries]
    routes: dict[str, list[tuple[_Sensor, Callable[[Any], Any]]]] = {}
    for s in sensors:
        for key, handler in s.handlers.items():
            routes.setdefault(key, []).append((s, handler))

    records: list[Record] = []
    clock = [0]  # log_ns: the simulation time in ns, strictly increasing, so a replay is paced by it

    def record(key: str, msg: msgspec.Struct, t: float) -> None:
        clock[0] = max(int(t * 1e9), clock[0] + 1)
        records.append(Record(clock[0], key, m.encode(msg)))

    last_progress = -1.0
    for t, key, msg in simulator.events(duration):
        record(f"{robot}/{key}", msg, t)
        for s, handler in routes.get(key, ()):
            try:
                out = handler(msg)
            except Rejected as err:
                s.reject(err.reason)
                continue
            except Exception as err:  # as the component's dispatch: counted, and the run goes on
                s.reject(f"error {type(err).__name__}")
                continue
            for objects in outputs(out):
                record(s.key, objects, t)
        if progress is not None and t - last_progress >= 1.0:
            progress(t, duration)
            last_progress = t
    if progress is not None:
        progress(duration, duration)
    for s in sensors:
        if s.flush is not None:
            for objects in outputs(s.flush()):
                record(s.key, objects, duration)
    cfg = load_mpi_config(mpi_config or where["mpi"][0], fusion,
                          settings=None if mpi_config else given.get("mpi"))
    records = refuse(records, cfg)
    ev = evaluate_records(records, opts.scenario, duration, gate=opts.gate, mot_period=opts.mot_period,
                          left_out=left_out)
    ev.extra["rejected_inputs"] = {s.name: dict(s.rejected) for s in sensors}
    return ExperimentResult(evaluation=ev, records=records, launched=[s.name for s in sensors],
                            missing=missing, deaths=[], events=[], duration=duration, logs=None)
