"""Running the experiment with a rich progress bar (shared by `mmr experiment` and `mmr demo`)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from mmr.experiment.runner import ExperimentOptions, ExperimentResult, run_experiment


@contextmanager
def progress_bar(err: Console, description: str, waiting: str
                 ) -> Iterator[tuple[Callable[[float, float], None], Callable[[str], None]]]:
    """A bar on `err`; yields (on_progress(sim_time, duration), on_event(text)) to drive it. Before the
    first simulated second it shows `waiting`."""
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"),
                  TimeElapsedColumn(), console=err) as progress:
        task = progress.add_task(description, total=1.0, info=waiting)

        def on_progress(t: float, total: float) -> None:
            info = f"{t:.1f} / {total:.0f} s of simulation" if t > 0 else waiting
            progress.update(task, completed=min(1.0, t / total) if total else 0.0, info=info)

        def on_event(e: str) -> None:
            progress.console.print(f"[dim]{e}[/dim]")

        yield on_progress, on_event


def run_with_progress(opts: ExperimentOptions, err: Console,
                      before_stop: Callable[[int], None] | None = None) -> ExperimentResult | None:
    """Runs the experiment with a progress bar on `err`; None (with the reason printed) on failure."""
    with progress_bar(err, f"experiment {opts.scenario}", "starting components") as (on_progress, on_event):
        try:
            return run_experiment(opts, progress=on_progress, on_event=on_event, before_stop=before_stop)
        except (RuntimeError, TimeoutError, ValueError, OSError) as exc:
            err.print(f"[red]experiment failed: {exc}[/red]")
            return None
