"""Running the experiment with a rich progress bar (shared by `mmr experiment` and `mmr demo`)."""

from __future__ import annotations

from collections.abc import Callable

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from mmr.experiment.runner import ExperimentOptions, ExperimentResult, run_experiment


def run_with_progress(opts: ExperimentOptions, err: Console,
                      before_stop: Callable[[int], None] | None = None) -> ExperimentResult | None:
    """Runs the experiment with a progress bar on `err`; None (with the reason printed) on failure."""
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"),
                  TimeElapsedColumn(), console=err) as progress:
        task = progress.add_task(f"experiment {opts.scenario}", total=1.0, info="starting components")

        def on_progress(t: float, total: float) -> None:
            info = f"{t:.1f} / {total:.0f} s of simulation" if t > 0 else "waiting for the components"
            progress.update(task, completed=min(1.0, t / total) if total else 0.0, info=info)

        def on_event(e: str) -> None:
            progress.console.print(f"[dim]{e}[/dim]")

        try:
            return run_experiment(opts, progress=on_progress, on_event=on_event, before_stop=before_stop)
        except (RuntimeError, TimeoutError, ValueError, OSError) as exc:
            err.print(f"[red]experiment failed: {exc}[/red]")
            return None
