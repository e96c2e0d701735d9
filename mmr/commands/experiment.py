"""`mmr experiment paper`: the paper's experiment (section 5) through the running system, scored."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from mmr.commands import non_negative_number, port_number, positive_number

if TYPE_CHECKING:
    from rich.console import Console

    from mmr.experiment.runner import ExperimentOptions, ExperimentResult


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "experiment", help="run the paper's experiment on the simulated robot and print its tables",
        description="Launches the real components as processes over Zenoh with the simulator in place of "
                    "the drivers, records every stream, and prints the paper's tables (per source and "
                    "fused: id and type counts with mean confidences, position error, fps) and the fused "
                    "output's CLEAR MOT and identity metrics.")
    p.add_argument("which", choices=["paper"], help="the experiment (the paper's section 5)")
    p.add_argument("--scenario", default=None,
                   help="away | closer (etc/scenarios/), or a scenario file (default away; with "
                        "--from-recording, the recording's)")
    p.add_argument("--duration", type=positive_number, default=None,
                   help="seconds of simulation (default: the scenario's)")
    p.add_argument("--sensors", default=None,
                   help="comma-separated sensors to run (lidar, vision, faces, rfid or the paper's column "
                        "names); default all: ablations (with --from-recording: the others' recorded objects "
                        "are left out)")
    p.add_argument("--json", type=Path, default=None, help="write the results as JSON to this file")
    p.add_argument("--plots", type=Path, default=None, help="write the PNG plots into this folder")
    p.add_argument("--markdown", type=Path, default=None,
                   help="write the tables as Markdown, each cell 'this run / paper', to this file")
    p.add_argument("--record", type=Path, default=None, help="write every stream to this MCAP file")
    p.add_argument("--speed", type=non_negative_number, default=1.0,
                   help="simulation seconds per wall second (default 1; a live run)")
    p.add_argument("--port", type=port_number,
                   default=None, help="Zenoh hub port (default: etc/paper.toml's)")
    p.add_argument("--deployment", type=Path, default=None,
                   help="deployment file (default etc/paper.toml); configs beside it are used before the "
                        "project's etc/ (a copy with tuned configs)")
    p.add_argument("--out", type=Path, default=None,
                   help="folder for logs (default out/experiment, in the current directory)")
    p.add_argument("--gate", type=positive_number, default=1.0,
                   help="attribution gate in metres (default 1.0)")
    p.add_argument("--error-structure", action="store_true",
                   help="also print how each source's person error is made (bias, what averaging leaves, "
                        "error correlation of sensor pairs) and add it to the JSON as \"error_structure\"")
    offline = p.add_argument_group(
        "offline", "instead of launching the system: score a recorded run again, its recorded objects "
                   "fused by the fusion core with other settings, or run everything in this process "
                   "(seconds, deterministic)")
    where = offline.add_mutually_exclusive_group()
    where.add_argument("--from-recording", type=Path, default=None, metavar="MCAP",
                       help="a recording of this experiment (--record, or the demo's): scored again with its "
                            "own scenario, duration and [fusion] settings, some replaced by --fusion")
    where.add_argument("--in-process", action="store_true",
                       help="the simulator and every sensor component's worker in this process, in "
                            "simulation-time order, then the fusion core: no processes, no transport, the "
                            "same tables for the same configs; for sweeps of the sensor models (--sim)")
    offline.add_argument("--sim", action="append", default=[], metavar="KEY=VALUE",
                         help="with --in-process: replace one setting of etc/sim.toml (a TOML value; "
                              "TABLE.KEY), e.g. --sim detector.jitter=0.2; repeatable")
    offline.add_argument("--set", action="append", default=[], metavar="ENTRY.KEY=VALUE", dest="settings",
                         help="with --in-process: replace one setting of a sensor entry's config (lidar, "
                              "vision, faces, rfid; a TOML value; ENTRY.TABLE.KEY), e.g. --set "
                              "rfid.window.window_s=0.25; repeatable")
    offline.add_argument("--mpi-config", type=Path, default=None,
                         help="the MPI config whose [fusion] settings are used (default: the deployment's, "
                              "etc/mpi.toml)")
    offline.add_argument("--fusion", action="append", default=[], metavar="KEY=VALUE",
                         help="replace one [fusion] setting (a TOML value), e.g. --fusion confirm_inputs=3; "
                              "repeatable")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from mmr.experiment.report import print_report

    console = Console(width=max(Console().width, 120))
    err = Console(stderr=True, soft_wrap=True)  # messages stay whole lines, for logs and grep
    if (args.sim or args.settings) and not args.in_process:
        err.print("mmr experiment: --sim and --set need --in-process (a live run uses the deployment's "
                  "configs)")
        return 2
    if args.in_process and (args.port is not None or args.out is not None):
        err.print("mmr experiment: --port and --out are for a live run; --in-process launches nothing")
        return 2
    if args.sensors and args.from_recording is None:  # a recording's generators are known once it is read
        from mmr.experiment.runner import sensor_list

        try:
            args.sensor_names = sensor_list(args.sensors)  # a live or in-process run: the four sensors
        except ValueError as exc:
            err.print(f"mmr experiment: {exc}", markup=False)
            return 2
    if args.from_recording is not None:
        result = _refused(args, err)
        if result is None:
            return 2
    elif args.in_process:
        args.scenario = args.scenario or "away"
        result = _in_process(args, err)
        if result is None:
            return 2
    else:
        if args.fusion or args.mpi_config is not None:
            err.print("mmr experiment: --fusion and --mpi-config need --from-recording or --in-process (a "
                      "live run uses the deployment's configs)")
            return 2
        args.scenario = args.scenario or "away"
        result = _launched(args, err)
        if result is None:
            return 1
    print_report(result.evaluation, args.scenario, result.duration, console, result.missing, result.deaths)
    results = result.evaluation.to_json()
    if args.error_structure:
        from mmr.experiment.error_structure import error_structure
        from mmr.experiment.report import error_structure_tables

        if "person" in result.evaluation.tables:
            results["error_structure"] = error_structure(result.evaluation, "person")
            for t in error_structure_tables(results["error_structure"]):
                console.print(t)
        else:
            err.print("mmr experiment: --error-structure: the scenario has no evaluated person")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2))
        err.print(f"results: {args.json}")
    if args.markdown is not None:
        from mmr.experiment.report import markdown_report

        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        args.markdown.write_text(markdown_report(result.evaluation, args.scenario, result.duration))
        err.print(f"tables: {args.markdown}")
    if args.plots is not None:
        from mmr.experiment.plots import write_plots

        for path in write_plots(result.evaluation, args.plots, f"{args.scenario}"):
            err.print(f"plot: {path}")
    if args.record is not None:
        from mmr.experiment.recording import write_mcap

        n = write_mcap(args.record, result.records)
        err.print(f"recording: {args.record} ({n} messages)")
    return 0


def _options(args: argparse.Namespace) -> ExperimentOptions:
    """The run the command line asks for (a live or an in-process one)."""
    from mmr.experiment.runner import ExperimentOptions

    opts = ExperimentOptions(scenario=args.scenario, duration=args.duration, speed=args.speed, port=args.port,
                             sensors=getattr(args, "sensor_names", None),
                             gate=args.gate)
    if args.deployment is not None:
        opts.deployment = args.deployment
    if args.out is not None:
        opts.out_dir = args.out
    return opts


def _launched(args: argparse.Namespace, err: Console) -> ExperimentResult | None:
    from mmr.config import ConfigError
    from mmr.deployment import load_deployment, shipped_configs_used
    from mmr.experiment.progress import run_with_progress

    opts = _options(args)
    if args.deployment is not None:  # a copy with tuned configs: say which entries still use the project's
        try:
            for line in shipped_configs_used(load_deployment(opts.deployment)[1], opts.deployment):
                err.print(line, markup=False)
        except ConfigError as exc:
            err.print(f"mmr experiment: {exc}", markup=False)
            return None
    return run_with_progress(opts, err)


def _in_process(args: argparse.Namespace, err: Console) -> ExperimentResult | None:
    """The whole experiment in this process (mmr.experiment.inprocess), with a progress bar."""
    from mmr.config import ConfigError, key_values
    from mmr.experiment.inprocess import run_in_process
    from mmr.experiment.offline import fusion_overrides
    from mmr.experiment.progress import progress_bar
    from mmr.sim.scenario import ScenarioError
    from mpi import InvalidSettings

    opts = _options(args)
    try:
        sim = key_values(args.sim, "--sim", "detector.jitter=0.2")
        components = key_values(args.settings, "--set", "rfid.window.window_s=0.25")
        fusion = fusion_overrides(args.fusion)
        with progress_bar(err, f"in process {args.scenario}", "loading the models") as (on_progress, _):
            result = run_in_process(opts, sim=sim, components=components, fusion=fusion,
                                    mpi_config=args.mpi_config, progress=on_progress)
    except (ValueError, OSError, ConfigError, ScenarioError, InvalidSettings, RuntimeError) as exc:
        err.print(f"mmr experiment: {exc}", markup=False)
        return None
    for name, reasons in result.evaluation.extra["rejected_inputs"].items():
        if reasons:  # e.g. a --set value that makes a worker fail on every input: its column stays empty
            err.print(f"mmr experiment: {name} rejected " + ", ".join(f"{n} ({r})" for r, n in
                                                                      sorted(reasons.items())), markup=False)
    replaced = ", ".join([*args.sim, *args.settings, *args.fusion]) or "none"
    err.print(f"ran {args.scenario} in process (replaced: {replaced})")
    return result


def _refused(args: argparse.Namespace, err: Console) -> ExperimentResult | None:
    """The recording's objects fused again offline, scored. The fusion settings are those the recorded MPI
    ran with (its heartbeats carry them), unless --mpi-config or --deployment names others; --fusion
    replaces some of them. The scenario and duration are the recording's too."""
    from collections import Counter

    from mmr.config import ConfigError
    from mmr.experiment.offline import (
        fusion_differences,
        fusion_overrides,
        leave_out,
        load_mpi_config,
        recorded_fusion,
        refuse,
        with_fusion,
    )
    from mmr.experiment.recording import read_mcap, recorded_duration, recorded_parameters, recorded_scenario
    from mmr.experiment.runner import ExperimentResult, available_entries, evaluate_records, sensor_list
    from mmr.sim.scenario import ScenarioError
    from mpi import InvalidSettings

    mpi_config = args.mpi_config
    explicit = args.mpi_config is not None or args.deployment is not None
    try:
        if mpi_config is None:  # the deployment's MPI, as --in-process and a live run use it
            _, where, missing = available_entries(_options(args).deployment)
            if "mpi" not in where:
                err.print(f"mmr experiment: no runnable 'mpi' entry in the deployment ({missing}); "
                          "give --mpi-config")
                return None
            mpi_config = where["mpi"][0]
        records = read_mcap(args.from_recording)
        recorded_name = recorded_scenario(records)
        covered = recorded_duration(records)
        if recorded_name is None and args.scenario is None and covered is not None:
            err.print(f"mmr experiment: {args.from_recording} does not name its scenario (recorded before "
                      "the ground truth said it): scored as 'away'; give --scenario if it was another",
                      markup=False)
        args.scenario = _recorded_scenario(args.scenario, recorded_name, args.from_recording)
        # the simulator's heartbeat says what it was asked for (recordings that name their scenario:
        # before, it did not show the runner's MMR_SIM_* settings)
        sim = recorded_parameters(records, "sim") if recorded_name else {}
        unreadable = False
        try:
            recorded = recorded_fusion(recorded_parameters(records, "mpi"))
        except InvalidSettings as exc:  # a recording of another version, with settings not known here
            if not explicit:
                raise InvalidSettings(f"{exc}; give --mpi-config to re-fuse it with a config's settings"
                                      ) from None
            err.print(f"mmr experiment: the recorded MPI settings are not readable here ({exc})",
                      markup=False)
            recorded, unreadable = None, True
        file_cfg = load_mpi_config(mpi_config)
        file_fusion = file_cfg.fusion
        use_recorded = recorded is not None and not explicit
        cfg = with_fusion(file_cfg, fusion_overrides(args.fusion), fusion=recorded if use_recorded else None,
                          where=str(mpi_config))
        duration = args.duration or _recorded_sim_duration(sim, args.scenario) or covered
        if not args.duration and covered is not None and duration is not None and covered < duration - 0.5:
            err.print(f"mmr experiment: {args.from_recording} has ground truth for {covered:.1f} s of the "
                      f"{duration:g} s asked (a run cut short): the rates are of those {covered:.1f} s",
                      markup=False)
            duration = covered
        # generators of the recording beyond the paper's count too (a sensor of one's own)
        sensors = sensor_list(args.sensors, also=_recorded_generators(records)) if args.sensors else None
    except (ValueError, OSError, ConfigError, InvalidSettings, ScenarioError) as exc:  # RecordingError too
        err.print(f"mmr experiment: {exc}", markup=False)
        return None
    if duration is None:
        err.print(f"mmr experiment: {args.from_recording} has no ground truth to score against")
        return None
    left_out: list[str] = []
    if sensors:  # an ablation of the recorded run: the left-out generators' objects never reach the MPI
        records, left_out = leave_out(records, sensors)
    skipped: Counter[str] = Counter()
    records = refuse(records, cfg, skipped)
    for key, n in sorted(skipped.items()):
        err.print(f"mmr experiment: skipped {n} message(s) on {key} that the MPI would reject "
                  "(undecodable, another frame or a non-finite clock)", markup=False)
    try:
        ev = evaluate_records(records, args.scenario, duration, gate=args.gate, left_out=left_out)
    except ValueError as exc:  # e.g. no decodable ground truth
        err.print(f"mmr experiment: {args.from_recording}: {exc}", markup=False)
        return None
    replaced = ", ".join(args.fusion) or "none"
    if use_recorded:
        differ = fusion_differences(recorded, file_fusion)
        note = f"; unlike {mpi_config}: {', '.join(differ)}" if differ else f", as in {mpi_config}"
        err.print(f"re-fused {args.from_recording} ({args.scenario}, {duration:g} s) with the [fusion] "
                  f"settings its MPI ran with{note} (replaced: {replaced})", markup=False)
    else:
        if recorded is not None and (differ := fusion_differences(recorded, file_fusion)):
            err.print("mmr experiment: the recorded MPI ran with other [fusion] settings: "
                      f"{', '.join(differ)}", markup=False)
        source = "" if recorded is not None or unreadable else "; the recording carries no MPI settings"
        err.print(f"re-fused {args.from_recording} ({args.scenario}, {duration:g} s) with {mpi_config}"
                  f"{source} (replaced: {replaced})", markup=False)
    return ExperimentResult(evaluation=ev, records=records, launched=[], missing=[], deaths=[], events=[],
                            duration=duration, logs=None)


def _recorded_generators(records: list) -> set[str]:
    """The generators whose objects a recording holds (`<robot>/objects/<generator>`)."""
    return {r.key.rsplit("/", 1)[-1] for r in records if "/objects/" in r.key}


def _recorded_scenario(given: str | None, recorded: str | None, path: Path) -> str:
    """The scenario to score a recording against: the recorded one (a file of that name in etc/scenarios,
    unless --scenario gives its file); a --scenario of another name is an error (the paper's rows and
    the evaluated objects would be another run's)."""
    from mmr.sim.scenario import load_scenario

    if recorded is None:
        return given or "away"
    if given is not None and load_scenario(given).name != recorded:
        raise ValueError(f"{path} is a run of scenario {recorded!r}, not {given!r} (leave --scenario out "
                         "to score it against its own)")
    return given or recorded


def _recorded_sim_duration(sim: dict[str, str], scenario: str) -> float | None:
    """The seconds of simulation the recorded simulator was asked for (its own scenario's when 0)."""
    from mmr.sim.scenario import load_scenario

    try:
        asked = float(sim["sim.duration"])
    except (KeyError, ValueError):
        return None
    return asked if asked > 0 else load_scenario(scenario).duration
