"""`mmr launch etc/<deployment>.toml`: runs a whole deployment with a live status table until Ctrl-C."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from mmr.commands import non_negative_number, port_number

if TYPE_CHECKING:
    from mmr.transport import TransportConfig

CHECK_TIMEOUT = 120.0  # s a component's --check may take


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "launch", help="run a deployment: every component its own process, restarted when it dies",
        description="Starts every component of a deployment file as its own process, shows a live status "
                    "table, restarts components that die (with backoff), writes one log per component "
                    "and stops everything on Ctrl-C (exit code 0; 1 if a component did not stop "
                    "cleanly).")
    p.add_argument("deployment", type=Path, help="deployment TOML ([deployment], [transport], [[component]])")
    p.add_argument("--port", type=port_number,
                   help="hub port for the whole deployment (overrides [transport])")
    p.add_argument("--log-dir", type=Path, help="per-component log folder (overrides [deployment] log_dir)")
    p.add_argument("--no-table", action="store_true",
                   help="print events only, no live table (the default when stdout is not a terminal)")
    p.add_argument("--check", action="store_true",
                   help="only validate: the deployment, then each component's config (`python -m <module> "
                        "<config> --check`); exit 0 when all are fine")
    p.add_argument("--duration", type=non_negative_number, default=0.0,
                   help="stop by itself after this many seconds (0: run until Ctrl-C/SIGTERM)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import signal
    import sys
    import threading
    import time

    from rich.console import Console
    from rich.live import Live
    from rich.markup import escape
    from rich.text import Text

    from mmr.config import ConfigError
    from mmr.deployment import load_deployment, shipped_configs_used
    from mmr.launcher import Launcher, transport_for
    from mmr.status_view import render_table
    from mmr.transport import PortInUse

    console = Console()
    if not console.is_terminal:
        console = Console(width=160)
    try:
        loaded = load_deployment(args.deployment)
    except ConfigError as err:
        console.print(f"[bold red]error:[/] {escape(str(err))}", highlight=False)
        return 2
    dep = loaded[0]
    transport = transport_for(dep, args.port)  # --port was checked by its argparse type
    for line in shipped_configs_used(loaded[1], Path(args.deployment)):
        print(line, file=sys.stderr)  # a copied deployment using a shipped config: said, not silent
    if args.check:
        return check(loaded, transport)
    stop = threading.Event()

    def on_signal(_signum: int, _frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    table = not args.no_table and sys.stdout.isatty()
    launcher = Launcher(loaded, transport=transport, log_dir=args.log_dir,
                        on_event=None if table else lambda m: print(m, flush=True))
    title = f"{dep.deployment.name} (port {launcher.transport_config.port}, logs {launcher.log_dir})"
    deadline = time.monotonic() + args.duration if args.duration > 0 else float("inf")
    try:
        try:
            launcher.start()
        except PortInUse as err:
            console.print(f"[bold red]error:[/] {escape(str(err))}", highlight=False)
            return 1
        if table:
            with Live(render_table(launcher.status(), title), console=console, refresh_per_second=4) as live:
                while not stop.wait(0.5) and time.monotonic() < deadline:
                    from rich.console import Group

                    events = Text("\n".join(list(launcher.events)[-8:]))  # log lines, never markup
                    live.update(Group(render_table(launcher.status(), title), events))
        else:
            while not stop.wait(0.5) and time.monotonic() < deadline:
                pass
    finally:
        codes = launcher.stop()
    if table:
        console.print(render_table(launcher.status(), title))
        console.print(Text("\n".join(list(launcher.events)[-5:])), highlight=False)
    bad = {n: c for n, c in codes.items() if c not in (0, None, -signal.SIGTERM)}
    if bad:
        from mmr.launcher import CONFIG_ERROR_EXIT, exit_reason

        print("components that did not end cleanly: " + ", ".join(
            f"{n} ({exit_reason(c)}{': its config is invalid' if c == CONFIG_ERROR_EXIT else ''})"
            for n, c in sorted(bad.items())), file=sys.stderr)
    return 1 if bad else 0  # so that a script or CI sees a run that failed


def check(loaded: tuple, transport: TransportConfig) -> int:
    """Runs every component's `--check` (in parallel, each with the command line and environment the
    launcher would give it) and prints one line each; a check that does not end in 120 s fails."""
    import subprocess
    import time

    from mmr.component import CHECK_OK
    from mmr.launcher import component_command, component_env

    dep, where = loaded
    procs = {}
    for e in dep.component:
        cmd = component_command(e, where[e.name][0], "--check")
        procs[e.name] = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                         env=component_env(e, transport))
    bad = 0
    deadline = time.monotonic() + CHECK_TIMEOUT  # they run together, so they share one deadline
    for name, proc in procs.items():
        try:
            out, _ = proc.communicate(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
            timed_out = True
        else:
            timed_out = False
        lines = [ln for ln in out.splitlines() if ln.strip()]
        last = lines[-1] if lines else ""
        if timed_out:
            bad += 1
            print(f"FAIL  {name} (no answer within {CHECK_TIMEOUT:g} s, killed): {last}")
        elif proc.returncode == 0 and CHECK_OK in last:  # the component base's answer to --check
            print(f"ok    {name}: {last}")
        elif proc.returncode == 0:  # a module that is no component runs its own code and exits 0
            bad += 1
            print(f"FAIL  {name} (its module did not answer --check as a component does): {last[:80]}")
        else:
            bad += 1
            print(f"FAIL  {name} (exit code {proc.returncode}): {last}")
    print(f"{len(procs) - bad} of {len(procs)} components ok")
    return 0 if bad == 0 else 1
