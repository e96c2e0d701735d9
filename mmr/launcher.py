"""Runs a deployment: each component its own process, restarted with backoff when it dies, one log each.

    with Launcher("etc/robot.toml", transport=TransportConfig(port=17100)) as launcher:
        launcher.wait_running(timeout=30)       # every component heartbeating "running"
        for view in launcher.status(): ...      # ComponentView rows (the `mmr launch` table)
    # leaving the block stops every component (SIGTERM, then SIGKILL after stop_timeout)

The launcher opens its own Zenoh session first (so it is the hub of the deployment's port), follows the
components' heartbeats on `<robot>/status/<name>`, and passes the deployment's `[transport]` to every
child in `MMR_TRANSPORT`. Children run in their own process session, so a Ctrl-C in the terminal reaches
the launcher only, which then stops each child once, cleanly. A child that exits while the launcher
runs is restarted after a backoff (doubling from `backoff_initial` to `backoff_max`, reset after
`backoff_reset` s of life), with a message saying why it died (exit code or signal, its last log line);
a child that exits with code 2 (its config is invalid), or whose module cannot be found, is not
restarted: that needs a human.
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

from mmr import messages
from mmr.component import LAUNCHER_ENV
from mmr.config import ComponentSection
from mmr.deployment import ComponentEntry, Deployment, load_deployment
from mmr.messages import ComponentStatus, LaunchedComponent, LauncherStatus, MessageError
from mmr.status_view import ComponentView, StatusBook
from mmr.transport import ENV_VAR, Transport, TransportConfig, transport_to_env, with_overrides

log = logging.getLogger("mmr.launcher")

__all__ = ["Launcher"]

CONFIG_ERROR_EXIT = 2


class _Child:
    def __init__(self, entry: ComponentEntry, config: Path, section: ComponentSection,
                 log_path: Path) -> None:
        self.entry, self.config, self.section, self.log_path = entry, config, section, log_path
        self.proc: subprocess.Popen[bytes] | None = None
        self.started_at = 0.0
        self.restarts = 0
        self.backoff = 0.0
        self.restart_at: float | None = None
        self.last_exit = ""
        self.given_up = False

    @property
    def status_key(self) -> str:
        return f"{self.section.robot}/status/{self.section.name}"


def exit_reason(code: int) -> str:
    if code < 0:
        try:
            return f"killed by signal {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with code {code}"


def _last_line(path: Path) -> str:
    try:
        with path.open("rb") as f:
            f.seek(max(0, f.seek(0, os.SEEK_END) - 4096))
            lines = [ln for ln in f.read().decode(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    return lines[-1].strip() if lines else ""


class Launcher:
    """Starts, watches, restarts and stops the components of a deployment.

    Args:
        deployment: a deployment file (or an already loaded `(Deployment, where)` pair from
            `mmr.deployment.load_deployment`).
        transport: replaces the deployment's `[transport]` (e.g. a test's own port).
        log_dir: replaces `[deployment] log_dir`.
        on_event: called with each event message (start, death, restart, stop); they are logged too.
    Raises:
        ConfigError: the deployment file (or a component's `[component]` table) is invalid.
        PortInUse: (from `start`) another process holds the deployment's hub port.
    """

    def __init__(self, deployment: str | Path | tuple[Deployment, dict[str, tuple[Path, ComponentSection]]],
                 *, transport: TransportConfig | None = None, log_dir: str | Path | None = None,
                 on_event: Callable[[str], None] | None = None) -> None:
        dep, where = load_deployment(deployment) if isinstance(deployment, (str, Path)) else deployment
        self.deployment = dep
        self.transport_config = transport or dep.transport
        self.log_dir = Path(log_dir if log_dir is not None else dep.deployment.log_dir)
        self.events: deque[str] = deque(maxlen=200)
        self._on_event = on_event
        self._children = {e.name: _Child(e, *where[e.name], self.log_dir / f"{e.name}.log")
                          for e in dep.component}
        self.book = StatusBook(heartbeat_timeout=dep.deployment.heartbeat_timeout)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._monitor: threading.Thread | None = None
        self.transport: Transport | None = None

    # --- life cycle ------------------------------------------------------------------------------

    def start(self) -> Launcher:
        """Opens the hub session, subscribes the heartbeats and starts every component."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.transport = Transport(self.transport_config, role="hub")
        for child in self._children.values():
            self.transport.subscriber(child.status_key, self._on_status)
        self.transport.queryable(launcher_key(self.deployment.deployment.name), self._on_query)
        with self._lock:
            for child in self._children.values():
                self._spawn(child)
        self._monitor = threading.Thread(target=self._watch, name="launcher-monitor", daemon=True)
        self._monitor.start()
        return self

    def stop(self, timeout: float | None = None) -> dict[str, int | None]:
        """Stops every component (SIGTERM, then SIGKILL after `stop_timeout`); returns their exit codes."""
        self._stop.set()
        if self._monitor is not None:
            self._monitor.join(5.0)
        timeout = self.deployment.deployment.stop_timeout if timeout is None else timeout
        codes: dict[str, int | None] = {}
        with self._lock:
            running = [c for c in self._children.values() if c.proc is not None and c.proc.poll() is None]
            for child in running:
                child.proc.send_signal(signal.SIGTERM)  # type: ignore[union-attr]
            deadline = time.monotonic() + timeout
            for child in running:
                try:
                    child.proc.wait(max(0.0, deadline - time.monotonic()))  # type: ignore[union-attr]
                except subprocess.TimeoutExpired:
                    self._event(f"{child.entry.name}: did not stop within {timeout:.0f} s of SIGTERM; "
                                "killing it")
                    child.proc.kill()  # type: ignore[union-attr]
                    child.proc.wait(5.0)  # type: ignore[union-attr]
            for name, child in self._children.items():
                codes[name] = child.proc.returncode if child.proc is not None else None
                if child in running and codes[name] is not None:
                    child.last_exit = f"stopped: {exit_reason(codes[name])}"  # type: ignore[arg-type]
        if running:
            self._event("stopped: " + ", ".join(f"{n} {exit_reason(c)}" for n, c in codes.items()
                                                if c is not None))
        if self.transport is not None:
            self.transport.close()
            self.transport = None
        return codes

    def __enter__(self) -> Launcher:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # --- what it shows ---------------------------------------------------------------------------

    def status(self) -> list[ComponentView]:
        """One row per component: process, heartbeat state, counters, rates, restarts, last exit."""
        rows = []
        now = time.monotonic()
        with self._lock:
            for name, child in self._children.items():
                alive = child.proc is not None and child.proc.poll() is None
                pid = child.proc.pid if child.proc is not None else 0
                view = self.book.view(child.status_key, name=name, pid=pid if alive else 0)
                if not alive:
                    if child.given_up:
                        view.state = "failed"
                    elif child.restart_at is not None:
                        view.state = f"restart in {max(0.0, child.restart_at - now):.1f}s"
                    else:
                        view.state = "exited"
                view.restarts = child.restarts
                view.last_exit = child.last_exit
                rows.append(view)
        return rows

    def launcher_status(self) -> LauncherStatus:
        """What this launcher knows of its components (what `mmr status` asks it for)."""
        return LauncherStatus(
            deployment=self.deployment.deployment.name, pid=os.getpid(), t=time.time(),
            components=[LaunchedComponent(name=r.name, status_key=r.key, pid=r.pid, state=r.state,
                                          restarts=r.restarts, last_exit=r.last_exit) for r in self.status()])

    def _on_query(self, query: object) -> None:
        try:
            query.reply(launcher_key(self.deployment.deployment.name),  # type: ignore[attr-defined]
                        messages.encode(self.launcher_status()))
        except Exception as err:  # a query must never disturb the launcher
            log.debug("launcher status query: %s", err)

    def pid(self, name: str) -> int | None:
        """The current process id of component `name` (None when it is not running)."""
        with self._lock:
            child = self._children[name]
            return child.proc.pid if child.proc is not None and child.proc.poll() is None else None

    def wait_running(self, timeout: float = 30.0, names: list[str] | None = None) -> bool:
        """Waits until the components (all, or `names`) heartbeat `running` from their current process."""
        wanted = names or list(self._children)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            rows = {r.name: r for r in self.status()}
            if all(rows[n].state == "running" and rows[n].pid and rows[n].status_pid == rows[n].pid
                   for n in wanted):
                return True
            time.sleep(0.05)
        return False

    # --- inside ------------------------------------------------------------------------------

    def _event(self, message: str) -> None:
        stamped = f"{time.strftime('%H:%M:%S')} {message}"
        self.events.append(stamped)
        log.info("%s", message)
        if self._on_event is not None:
            self._on_event(stamped)

    def _on_status(self, sample: object) -> None:
        try:
            st = messages.decode(sample.payload.to_bytes(), ComponentStatus)  # type: ignore[attr-defined]
        except MessageError as err:
            log.debug("bad heartbeat on %s: %s", sample.key_expr, err)  # type: ignore[attr-defined]
            return
        self.book.update(str(sample.key_expr), st)  # type: ignore[attr-defined]

    def _spawn(self, child: _Child) -> None:
        env = component_env(child.entry, self.transport_config,
                            {LAUNCHER_ENV: str(os.getpid()), "PYTHONUNBUFFERED": "1"})
        cmd = component_command(child.entry, child.config)
        with child.log_path.open("ab") as logfile:
            logfile.write(f"\n=== {time.strftime('%Y-%m-%d %H:%M:%S')} launcher: {' '.join(cmd)}\n".encode())
            logfile.flush()
            child.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=logfile,
                                          stderr=subprocess.STDOUT, env=env, start_new_session=True)
        child.started_at = time.monotonic()
        child.restart_at = None
        self._event(f"{child.entry.name}: started (pid {child.proc.pid}, log {child.log_path})")

    def _watch(self) -> None:
        dep = self.deployment.deployment
        while not self._stop.wait(0.1):
            now = time.monotonic()
            with self._lock:
                if self._stop.is_set():
                    return
                for child in self._children.values():
                    if child.proc is None:
                        continue
                    code = child.proc.poll()
                    if code is not None and child.restart_at is None and not child.given_up:
                        self._died(child, code, now, dep.restart)
                    elif child.restart_at is not None and now >= child.restart_at:
                        child.restarts += 1
                        try:
                            self._spawn(child)
                        except OSError as err:  # e.g. the log folder vanished: say so, try again later
                            child.restart_at = now + max(child.backoff, 1.0)
                            self._event(f"{child.entry.name}: cannot start ({err}); trying again in "
                                        f"{child.restart_at - now:.1f} s")

    def _died(self, child: _Child, code: int, now: float, restart: bool) -> None:
        reason = exit_reason(code)
        last = _last_line(child.log_path)
        child.last_exit = reason
        why = f"{child.entry.name}: {reason} after {now - child.started_at:.1f} s"
        if last and code >= 0:
            why += f"; its last log line: {last}"
        if code == CONFIG_ERROR_EXIT:
            child.given_up = True
            self._event(f"{why}. Not restarted: its config is invalid (see {child.log_path})")
            return
        if code == 1 and "No module named" in last:  # python -m's answer, or an import of a missing package
            child.given_up = True
            self._event(f"{why}. Not restarted: a module cannot be found; is it installed, or its folder in "
                        "the entry's env PYTHONPATH (relative folders are of the directory mmr launch runs "
                        "in)?")
            return
        if not (restart and child.entry.restart):
            child.given_up = True
            self._event(f"{why}. Not restarted (restart is off)")
            return
        dep = self.deployment.deployment
        lived = now - child.started_at
        child.backoff = (dep.backoff_initial if lived >= dep.backoff_reset or child.backoff == 0.0
                         else min(dep.backoff_max, child.backoff * 2))
        child.restart_at = now + child.backoff
        self._event(f"{why}. Restarting in {child.backoff:.1f} s (restart #{child.restarts + 1})")


def launcher_key(deployment: str) -> str:
    """Where a deployment's launcher answers what it knows of its components (`LauncherStatus`)."""
    return f"mmr/launcher/{deployment}"


def component_command(entry: ComponentEntry, config: Path, *extra: str) -> list[str]:
    """A component's command line: `python -m <module> <config> <entry's args> <extra>`."""
    return [sys.executable, "-m", entry.module, str(config), *entry.args, *extra]


def component_env(entry: ComponentEntry, transport: TransportConfig,
                  extra: dict[str, str] | None = None) -> dict[str, str]:
    """A component's environment: ours, the entry's `env`, the deployment's transport (`MMR_TRANSPORT`)
    and `extra`."""
    return {**os.environ, **entry.env, ENV_VAR: transport_to_env(transport), **(extra or {})}


def transport_for(deployment: Deployment, port: int | None = None) -> TransportConfig:
    """The deployment's transport, with the hub port replaced when `port` is given.

    Raises:
        ValueError: `port` is not in 1..65535.
    """
    return with_overrides(deployment.transport, port=port)
