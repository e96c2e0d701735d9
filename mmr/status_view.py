"""Heartbeats into status rows and the status table that `mmr launch` and `mmr status` show."""

from __future__ import annotations

import threading
import time

import msgspec

from mmr.messages import ComponentStatus

__all__ = ["REJECTED_FROM", "ComponentView", "StatusBook", "render_table"]

REJECTED_FROM = "rejected_from_"
"""Prefix of a receiver's counter of the inputs it rejected from one sender (`rejected_from_<sender>`)."""


class ComponentView(msgspec.Struct, kw_only=True):
    """One row of the status table (also `mmr status --json`)."""

    name: str
    key: str = ""
    state: str = "no heartbeat"
    pid: int = 0  # the process the launcher runs (0: not running, or unknown to `mmr status`)
    status_pid: int = 0  # the process the last heartbeat came from
    age: float | None = None  # seconds since the last heartbeat
    period: float = 0.0
    received: int = 0
    published: int = 0
    dropped: int = 0
    rejected: int = 0
    queued: int = 0
    rate_in: float = 0.0  # received per second between the last two heartbeats
    rate_out: float = 0.0
    rejected_by: dict[str, int] = {}
    counters: dict[str, int] = {}
    restarts: int = 0
    last_exit: str = ""


class StatusBook:
    """The latest heartbeat of each status key, with rates from the previous one (thread-safe).

    Args:
        heartbeat_timeout: seconds without a heartbeat after which a component shows as `stale`.
    """

    def __init__(self, heartbeat_timeout: float = 5.0) -> None:
        self.heartbeat_timeout = heartbeat_timeout
        self._lock = threading.Lock()
        self._last: dict[str, tuple[ComponentStatus, float]] = {}
        self._rates: dict[str, tuple[float, float]] = {}

    def update(self, key: str, status: ComponentStatus) -> None:
        now = time.monotonic()
        with self._lock:
            prev = self._last.get(key)
            if prev is not None and prev[0].pid == status.pid and status.t > prev[0].t:
                dt = status.t - prev[0].t
                rin = (status.counters.get("received", 0) - prev[0].counters.get("received", 0)) / dt
                rout = (status.counters.get("published", 0) - prev[0].counters.get("published", 0)) / dt
                self._rates[key] = (max(0.0, rin), max(0.0, rout))
            elif prev is None or prev[0].pid != status.pid:
                self._rates[key] = (0.0, 0.0)
            self._last[key] = (status, now)

    def keys(self) -> list[str]:
        with self._lock:
            return sorted(self._last)

    def view(self, key: str, *, name: str | None = None, pid: int | None = None) -> ComponentView:
        """The row of `key`; with `pid`, a heartbeat of another (earlier) process counts as none yet."""
        with self._lock:
            entry = self._last.get(key)
            rates = self._rates.get(key, (0.0, 0.0))
        view = ComponentView(name=name or key.rsplit("/", 1)[-1], key=key, pid=pid or 0)
        if entry is None:
            return view
        st, seen = entry
        view.status_pid = st.pid
        view.age = time.monotonic() - seen
        if pid and st.pid != pid:
            view.state = "starting"
            return view
        c = st.counters
        view.state = "stale" if view.age > self.heartbeat_timeout and st.state == "running" else st.state
        view.period = st.period
        view.received, view.published = c.get("received", 0), c.get("published", 0)
        view.dropped, view.rejected = c.get("dropped", 0), c.get("rejected", 0)
        view.queued = c.get("queued", 0)
        view.rate_in, view.rate_out = rates
        view.rejected_by = dict(st.rejected)
        view.counters = dict(c)
        return view


_STATE_STYLE = {"running": "green", "starting": "yellow", "stopping": "yellow", "stale": "red",
                "failed": "bold red", "exited": "red", "no heartbeat": "dim"}


def render_table(rows: list[ComponentView], title: str = "") -> object:
    """A `rich.table.Table` of the rows (rich is imported here: the CLI stays fast to start)."""
    from rich.table import Table
    from rich.text import Text

    table = Table(title=title or None, expand=False)
    for col, justify in [("component", "left"), ("state", "left"), ("pid", "right"), ("beat", "right"),
                         ("in/s", "right"), ("out/s", "right"), ("received", "right"),
                         ("published", "right"), ("dropped", "right"), ("rejected", "left"),
                         ("restarts", "right"), ("last exit", "left")]:
        table.add_column(col, justify=justify)  # type: ignore[arg-type]
    for r in rows:
        style = _STATE_STYLE.get(r.state, "yellow")
        rejected = str(r.rejected)
        if r.rejected_by:
            rejected += " (" + ", ".join(f"{k} {v}" for k, v in sorted(r.rejected_by.items())) + ")"
        senders = sorted((k.removeprefix(REJECTED_FROM), v) for k, v in r.counters.items()
                         if k.startswith(REJECTED_FROM) and v)
        if senders:  # the MPI's per-generator count: whose objects they were
            rejected += " from " + ", ".join(f"{k} {v}" for k, v in senders)
        silent, errors = r.counters.get("silent_inputs", 0), r.counters.get("errors", 0)
        state = f"[{style}]{r.state}[/]" + (f" [yellow]({silent} input{'s' * (silent > 1)} silent)[/]"
                                             if silent else "")
        if errors:  # step(), on_idle() or teardown() raised: the log has the tracebacks
            state += f" [red]({errors} error{'s' * (errors > 1)})[/]"
        table.add_row(
            r.name, state, str(r.pid or r.status_pid or "-"),
            "-" if r.age is None else f"{r.age:.1f}s", f"{r.rate_in:.0f}", f"{r.rate_out:.0f}",
            str(r.received), str(r.published), f"[red]{r.dropped}[/]" if r.dropped else "0", Text(rejected),
            str(r.restarts), Text(r.last_exit),  # reasons and exits are the components' words, not markup
        )
    return table
