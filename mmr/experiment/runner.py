"""Runs the paper's experiment through the running system: the real components as processes over Zenoh
(the launcher), the simulator in place of the drivers, every stream recorded, then scored.

    result = run_experiment(ExperimentOptions(scenario="away", duration=60))
    print(result.evaluation.to_json())

The deployment is `etc/paper.toml` (a plain deployment file, also runnable with `mmr launch`). Entries
whose module or config is not there (a part of the project that has not landed) are left out and named in
`result.missing`; `--sensors` keeps only the named sensor entries (ablations). The simulator's scenario,
duration and speed are passed to it in MMR_SIM_* variables, and it starts once every other component
heartbeats `running`, so no input is lost while they start.
"""

from __future__ import annotations

import importlib.util
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import msgspec

from mmr import messages as m
from mmr.config import ComponentSection, load
from mmr.deployment import ComponentEntry, Deployment, config_path, entry_section
from mmr.experiment.evaluate import Evaluation, RunData, evaluate
from mmr.experiment.recording import Record, Recorder
from mmr.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
PAPER_DEPLOYMENT = ROOT / "etc" / "paper.toml"

# The deployment entries that are sensors (the rest: sim, mpi, bridges) and the paper's column of each
# generator (the last part of `<robot>/objects/<generator>`).
SENSOR_ENTRIES = {"lidar": "LIDAR", "vision": "objDetect", "faces": "faceRecog", "rfid": "RFID"}
COLUMNS = {"lidar": "LIDAR", "lidar_legs": "LIDAR", "vision": "objDetect", "objects": "objDetect",
           "objdetect": "objDetect", "faces": "faceRecog", "face": "faceRecog", "facerecog": "faceRecog",
           "rfid": "RFID", "rfid_locator": "RFID"}
PAPER_COLUMNS = ("faceRecog", "LIDAR", "objDetect", "RFID")


@dataclass
class ExperimentOptions:
    scenario: str = "away"
    duration: float | None = None  # seconds of simulation (None: the scenario's)
    sensors: list[str] | None = None  # deployment entry names or paper column names (None: all)
    speed: float = 1.0  # simulation seconds per wall second
    port: int | None = None  # Zenoh hub port (None: the deployment's)
    deployment: Path = PAPER_DEPLOYMENT
    out_dir: Path = Path("out") / "experiment"  # relative: the current directory, as the launcher's logs
    gate: float = 1.0  # metres, attribution gate
    mot_period: float = 0.1  # seconds between MOT frames
    drain: float = 3.0  # wall seconds after the scenario's end for the last outputs to arrive (the RFID
    #                     locator closes its last window 2 s after its input stops)
    start_timeout: float = 120.0  # wall seconds for the components to come up
    include: list[str] = field(default_factory=list)  # extra non-sensor entries to run (e.g. dsr_bridge)


@dataclass
class ExperimentResult:
    evaluation: Evaluation
    records: list[Record]
    launched: list[str]
    missing: list[str]  # entries that could not be launched, with why
    deaths: list[str]  # the launcher's reports of components that died during the run
    events: list[str]  # the launcher's events (starts, deaths, restarts)
    duration: float
    logs: Path | None  # None for a run scored again from a recording


def plan(opts: ExperimentOptions) -> tuple[float, Deployment, dict[str, tuple[Path, ComponentSection]],
                                          list[str], list[str]]:
    """What a run of `opts` is made of: its duration (the scenario's unless given), the deployment, the
    entries that can run (name -> config path and [component] section), why others cannot, and the
    columns an ablation leaves out on purpose. A deployment without a runnable simulator is an error."""
    duration = opts.duration if opts.duration else load_scenario(opts.scenario).duration
    dep, where, missing = available_entries(opts.deployment)
    if "sim" not in where:
        raise RuntimeError(f"{opts.deployment}: no runnable 'sim' entry ({missing})")
    left_out = [SENSOR_ENTRIES[e.name] for e in dep.component
                if e.name in SENSOR_ENTRIES and e.name in where and not wanted(e.name, opts.sensors)]
    return duration, dep, where, missing, left_out


def available_entries(path: Path) -> tuple[Deployment, dict[str, tuple[Path, ComponentSection]], list[str]]:
    """The deployment, the entries that can run (module importable, config present) and why others can't."""
    dep = load(path, Deployment)
    where: dict[str, tuple[Path, ComponentSection]] = {}
    missing: list[str] = []
    for e in dep.component:
        config = config_path(e.config, path)
        try:
            spec = importlib.util.find_spec(e.module)
        except (ImportError, ValueError):
            spec = None
        if spec is None:
            missing.append(f"{e.name} (module {e.module} not found)")
            continue
        if not config.is_file():
            missing.append(f"{e.name} (config {e.config} not found)")
            continue
        try:
            section = entry_section(e, config)  # with the entry's --set, as the launcher reads it
        except ValueError as err:  # ConfigError too
            missing.append(f"{e.name} (config {config}: {err})")
            continue
        where[e.name] = (config, section)
    return dep, where, missing


def sensor_list(text: str, also: Iterable[str] = ()) -> list[str]:
    """`--sensors` as names (entry names or the paper's column names, any case, and the names in `also`:
    a deployment's entries, a recording's generators); an unknown one is a ValueError naming it and the
    known ones: a typo would otherwise leave its sensor out silently."""
    import difflib

    names = [n.strip() for n in text.split(",")]
    known = sorted({*COLUMNS, *(c.lower() for c in PAPER_COLUMNS), *(n.lower() for n in also)})
    for name in names:
        if not name:
            raise ValueError(f"--sensors {text!r}: an empty name")
        if name.lower() not in known:
            near = difflib.get_close_matches(name.lower(), known, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise ValueError(f"--sensors: unknown sensor {name!r}{hint}; sensors: {', '.join(known)}")
    return names


def generator_wanted(generator: str, sensors: list[str] | None) -> bool:
    """Whether the objects of `generator` (the last part of `<robot>/objects/<generator>`, or a sensor's
    deployment entry name) belong to an ablation of `sensors` (entry names or the paper's column
    names; None: all)."""
    if sensors is None:
        return True
    want = {s.strip().lower() for s in sensors}
    column = COLUMNS.get(generator.lower())
    return generator.lower() in want or (column is not None and column.lower() in want)


def wanted(name: str, sensors: list[str] | None) -> bool:
    """Deployment entries that are not sensors always run."""
    return name not in SENSOR_ENTRIES or generator_wanted(name, sensors)


def run_experiment(opts: ExperimentOptions, *, progress: Callable[[float, float], None] | None = None,
                   on_event: Callable[[str], None] | None = None,
                   before_stop: Callable[[int], None] | None = None) -> ExperimentResult:
    """Runs one experiment; `progress(sim_time, duration)` while it runs, `on_event` with the launcher's
    events, `before_stop(port)` once the scenario is over, while everything still runs."""
    from mmr.launcher import Launcher, transport_for

    duration, dep, where, missing, left_out = plan(opts)
    if "mpi" not in where:
        missing.append("mpi: the experiment has no fused output")
    keep = [e for e in dep.component if e.name in where and wanted(e.name, opts.sensors)
            and (e.name in SENSOR_ENTRIES or e.name in ("sim", "mpi") or e.name in opts.include)]
    others = [where[e.name][1].name for e in keep if e.name != "sim"]
    entries: list[ComponentEntry] = []
    for e in keep:
        if e.name == "sim":
            env = {**e.env, "MMR_SIM_SCENARIO": opts.scenario, "MMR_SIM_DURATION": str(duration),
                   "MMR_SIM_SPEED": str(opts.speed), "MMR_SIM_WAIT_FOR": ",".join(others)}
            e = msgspec.structs.replace(e, env=env)
        entries.append(e)
    dep = msgspec.structs.replace(dep, component=entries)
    robot = where["sim"][1].robot
    transport = transport_for(dep, opts.port)
    logs = opts.out_dir / "logs"
    recorder = Recorder()
    sim_status: dict[str, int] = {}

    def on_status(sample: object) -> None:
        try:
            st = m.decode(sample.payload.to_bytes(), m.ComponentStatus)  # type: ignore[attr-defined]
        except m.MessageError:
            return
        sim_status.update(st.counters)

    last_gt = [-1.0]

    def on_gt(sample: object) -> None:
        payload = sample.payload.to_bytes()  # type: ignore[attr-defined]
        try:
            last_gt[0] = m.decode(payload, m.GroundTruth).header.stamp
        except m.MessageError:
            pass

    launcher = Launcher((dep, {e.name: where[e.name] for e in entries}), transport=transport, log_dir=logs,
                        on_event=on_event)
    launcher.start()
    try:
        tr = launcher.transport
        assert tr is not None
        tr.subscriber(f"{robot}/**", recorder.callback)
        tr.subscriber(f"{robot}/status/{where['sim'][1].name}", on_status)
        tr.subscriber(f"{robot}/sim/ground_truth", on_gt)
        deadline = time.monotonic() + opts.start_timeout + duration / max(opts.speed, 1e-3) * 2 + 30
        end_seen: float | None = None
        while time.monotonic() < deadline:
            if progress is not None:
                progress(max(0.0, last_gt[0]), duration)
            if sim_status.get("sim_finished", 0) >= 1 or last_gt[0] >= duration - 0.06:
                end_seen = end_seen or time.monotonic()
                if time.monotonic() - end_seen >= opts.drain:
                    break
            time.sleep(0.1)
        else:
            raise TimeoutError(f"the simulation did not finish in time (last ground truth at "
                               f"{last_gt[0]:.1f} s of {duration:.1f} s); see the logs in {logs}")
        if before_stop is not None:
            before_stop(transport.port)
        events = list(launcher.events)
    finally:
        launcher.stop()
    records = recorder.snapshot()
    ev = evaluate_records(records, opts.scenario, duration, gate=opts.gate, mot_period=opts.mot_period,
                          left_out=left_out)
    deaths = [e for e in events if "Restarting in" in e or "Not restarted" in e]
    return ExperimentResult(evaluation=ev, records=records, launched=[e.name for e in entries],
                            missing=missing, deaths=deaths, events=events, duration=duration, logs=logs)


def evaluate_records(records: list[Record], scenario: str, duration: float, *, gate: float = 1.0,
                     mot_period: float = 0.1, left_out: list[str] | None = None) -> Evaluation:
    """Scores recorded streams (a live run's, or an MCAP file's) against the scenario's evaluated objects.
    `left_out`: the columns an ablation left out on purpose (reported as such, not as missing)."""
    run = RunData()
    for r in records:
        if "/status/" in r.key or "/sensors/" in r.key or r.key.endswith("/odom"):
            continue
        try:
            run.add(r.key, m.decode_any(r.payload))
        except m.MessageError:
            continue
    ev = evaluate(run, tracked_objects(scenario), COLUMNS, duration=duration, gate=gate,
                  mot_period=mot_period, column_order=PAPER_COLUMNS)
    left = list(left_out or [])
    ev.extra["left_out"] = left
    ev.extra["missing_columns"] = [c for c in ev.extra["missing_columns"] if c not in left]
    return ev


def tracked_objects(scenario: str) -> dict[str, str]:
    """Table row -> ground-truth name: the scenario's evaluated (`track = true`) person and chair."""
    s = load_scenario(scenario)
    rows: dict[str, str] = {}
    for p in s.people:
        if p.track and "person" not in rows:
            rows["person"] = p.name
    for f in s.furniture:
        if f.track and f.kind not in rows:
            rows[f.kind] = f.name
    return rows
