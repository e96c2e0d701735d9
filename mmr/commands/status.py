"""`mmr status`: the status table of running components, from their heartbeats and status queries."""

from __future__ import annotations

import argparse
from pathlib import Path

from mmr.commands import key_expression, port_number, positive_number


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "status", help="show running components (state, rates, counters) from another terminal",
        description="Queries the components' status (<robot>/status/<name>) and listens to their heartbeats, "
                    "then prints the same table as `mmr launch`. Exit code 0 when every expected component "
                    "answers and is running, 1 otherwise.")
    p.add_argument("deployment", type=Path, nargs="?",
                   help="deployment TOML: its transport, and the components expected (default: any)")
    p.add_argument("--port", type=port_number,
                   help="hub port (default: the deployment's, or 7447)")
    p.add_argument("--connect", action="append", metavar="ENDPOINT", help="explicit connect endpoint")
    p.add_argument("--robot", default="*", type=key_expression, help="robot name to show (default: all)")
    p.add_argument("--listen-time", type=positive_number, default=2.5,
                   help="seconds to collect heartbeats (rates need two of them)")
    p.add_argument("--watch", action="store_true", help="refresh the table until Ctrl-C")
    p.add_argument("--json", action="store_true", help="print the rows as JSON instead of a table")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import time

    import msgspec
    from rich.console import Console
    from rich.live import Live
    from rich.markup import escape

    from mmr import messages
    from mmr.config import ConfigError
    from mmr.deployment import load_deployment
    from mmr.launcher import launcher_key
    from mmr.messages import ComponentStatus, LaunchedComponent, LauncherStatus, MessageError
    from mmr.status_view import StatusBook, render_table
    from mmr.transport import Transport, TransportConfig, with_overrides

    console = Console()
    if not console.is_terminal:
        console = Console(width=160)
    expected: dict[str, str] = {}  # status key -> deployment name
    transport = TransportConfig()
    timeout = 5.0
    launcher = ""  # the deployment's launcher's key: restarts, exits, processes
    if args.deployment is not None:
        try:
            dep, where = load_deployment(args.deployment)
        except ConfigError as err:
            console.print(f"[bold red]error:[/] {escape(str(err))}", highlight=False)
            return 2
        transport = dep.transport
        timeout = dep.deployment.heartbeat_timeout
        expected = {f"{s.robot}/status/{s.name}": n for n, (_, s) in where.items()}
        launcher = launcher_key(dep.deployment.name)
    try:
        transport = with_overrides(transport, port=args.port, connect=args.connect or None)
    except ValueError as err:
        console.print(f"[bold red]error:[/] {escape(str(err))}", highlight=False)
        return 2
    book = StatusBook(heartbeat_timeout=timeout)

    def feed(sample: object) -> None:
        try:
            st = messages.decode(sample.payload.to_bytes(), ComponentStatus)  # type: ignore[attr-defined]
        except MessageError:
            return
        book.update(str(sample.key_expr), st)  # type: ignore[attr-defined]

    launched: dict[str, LaunchedComponent] = {}  # status key -> what the launcher says of it

    def ask_launcher(tr: Transport) -> None:
        if not launcher:
            return
        for sample in tr.get(launcher, timeout=1.0):
            try:
                answer = messages.decode(sample.payload.to_bytes(), LauncherStatus)
            except MessageError:
                continue
            launched.update({c.status_key: c for c in answer.components})

    def rows() -> list:
        keys = sorted(set(book.keys()) | set(expected))
        views = []
        for k in keys:
            c = launched.get(k)
            view = book.view(k, name=expected.get(k), pid=c.pid if c is not None and c.pid else None)
            if c is not None:
                view.restarts, view.last_exit = c.restarts, c.last_exit
                if c.state != "running":  # exited, failed, waiting for a restart: the launcher knows
                    view.state = c.state
            views.append(view)
        return views

    selector = f"{args.robot}/status/*"
    with Transport(transport, role="spoke") as tr:
        tr.subscriber(selector, feed)
        time.sleep(0.2)  # let the peers' queryable declarations reach this new session
        for sample in tr.get(selector, timeout=1.0):
            feed(sample)
        ask_launcher(tr)
        if args.watch:
            try:
                with Live(render_table(rows()), console=console, refresh_per_second=2) as live:
                    while True:
                        time.sleep(0.5)
                        ask_launcher(tr)
                        live.update(render_table(rows()))
            except KeyboardInterrupt:
                return 0
        time.sleep(max(0.0, args.listen_time))
        ask_launcher(tr)
        result = rows()
    if args.json:
        print(msgspec.json.encode(result).decode())
    else:
        console.print(render_table(result, f"status on port {transport.port}") if result
                      else f"no component answered on {selector} (port {transport.port})")
    ok = bool(result) and all(r.state == "running" for r in result)
    return 0 if ok else 1
