"""`mmr demo` (what `make demo` runs): the whole system on the simulated robot, the paper's scenario."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from mmr.commands import non_negative_number, port_number, positive_number


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo", help="the whole system on the simulated robot (the paper's experiment), with its tables",
        description="Launches the simulator, every sensor component, the MPI and the DSR graph agent on the "
                    "paper's scenario, shows progress, prints the paper's tables and metrics, and leaves "
                    "the results, plots, recording, logs and the graph in an output folder.")
    p.add_argument("--scenario", default="away", help="away (default) | closer")
    p.add_argument("--duration", type=positive_number, default=None,
                   help="seconds of simulation (default: the scenario's)")
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder (default out/demo)")
    p.add_argument("--port", type=port_number,
                   default=None, help="Zenoh hub port (default: etc/paper.toml's)")
    p.add_argument("--speed", type=non_negative_number, default=1.0,
                   help="simulation seconds per wall second")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from mmr.experiment.plots import write_plots
    from mmr.experiment.progress import run_with_progress
    from mmr.experiment.recording import write_mcap
    from mmr.experiment.report import print_report
    from mmr.experiment.runner import ExperimentOptions

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    console = Console(width=max(Console().width, 120))
    err = Console(stderr=True, soft_wrap=True)  # messages stay whole lines, for logs and grep
    opts = ExperimentOptions(scenario=args.scenario, duration=args.duration, speed=args.speed, port=args.port,
                             out_dir=out, include=["dsr_bridge"])
    graph_file = out / "dsr_graph.json"
    has_inspect = _has_command("inspect")

    def export_graph(port: int) -> None:
        if not has_inspect:
            return
        cmd = [sys.executable, "-m", "mmr", "inspect", "--port", str(port), "export", str(graph_file)]
        try:
            subprocess.run(cmd, capture_output=True, timeout=20, check=False)
        except subprocess.TimeoutExpired:
            err.print("[yellow]graph export timed out[/yellow]")

    console.rule(f"mmr demo: the paper's experiment, scenario {args.scenario}")
    result = run_with_progress(opts, err, before_stop=export_graph)
    if result is None:
        return 1
    print_report(result.evaluation, args.scenario, result.duration, console, result.missing, result.deaths)
    (out / "results.json").write_text(json.dumps(result.evaluation.to_json(), indent=2))
    plots = write_plots(result.evaluation, out / "plots", args.scenario)
    n = write_mcap(out / "recording.mcap", result.records)
    console.rule("outputs")
    console.print(f"launched: {', '.join(result.launched)}")
    console.print(f"results:   {out / 'results.json'}")
    console.print(f"plots:     {', '.join(str(p) for p in plots)}")
    rec = out / "recording.mcap"
    console.print(f"recording: {rec} ({n} messages; `mmr replay {rec} --streams objects --port P` feeds "
                  "its objects to the MPI of a running deployment, see docs/experiment.md)")
    console.print(f"logs:      {result.logs}/")
    if has_inspect:
        if graph_file.exists():
            console.print(f"graph:     {graph_file}; open the viewer with "
                          f"`.venv/bin/mmr inspect --file {graph_file} serve` and browse http://127.0.0.1:8770")
        console.print("live graph: run `.venv/bin/mmr launch etc/paper.toml`, then in another terminal "
                      "`.venv/bin/mmr inspect --port 7460 serve` (http://127.0.0.1:8770)")
    else:
        console.print("graph viewer: not available in this build (no `mmr inspect`)")
    return 0


def _has_command(name: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(f"mmr.commands.{name}") is not None
