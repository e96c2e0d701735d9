"""The one place that opens Zenoh sessions: peer mode, loopback only by default, endpoints, TLS from config.

Topology on one host (the default, `listen` and `connect` empty): every session first tries to listen
on `tcp/127.0.0.1:<port>` (the "hub"); when another process holds that port it listens on an ephemeral
loopback port instead and connects to the hub ("spoke"). Zenoh's gossip then links the peers to each
other directly, so the system keeps working when the hub's process dies, and the next process to
start takes the port over. The launcher opens its own session first and so is the hub of a deployment.
Multicast scouting is off: nothing leaves the host unless a config names other endpoints.

Explicit `listen` / `connect` endpoints (e.g. `tcp/192.168.1.10:7447`, `tls/robot.local:7447`) replace
the automatic loopback ones, for systems spanning machines; `[transport.tls]` gives the certificates.

The deployment's `[transport]` table overrides each component's one: the launcher passes it to every
child in the `MMR_TRANSPORT` environment variable (JSON of the table); `python -m <module> x.toml`
honours the same variable and the `--port/--listen/--connect` options (see `mmr.component`).

Object streams are published with `CongestionControl.BLOCK` (Zenoh's default DROP loses messages in
bursts); `Transport.close()` undeclares every publisher, subscriber and queryable, then closes the session.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from collections.abc import Callable
from typing import Annotated, Any, Literal

import msgspec
import zenoh

log = logging.getLogger("mmr.transport")

ENV_VAR = "MMR_TRANSPORT"
"""Environment variable holding a JSON `[transport]` table that replaces the config file's one."""


class TlsConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """`[transport.tls]`: TLS links (endpoints `tls/host:port`); paths to PEM files."""

    root_ca_certificate: str
    """The CA certificate that signs the peers' certificates."""
    listen_certificate: str = ""
    """This peer's certificate when it listens (required to listen on TLS)."""
    listen_private_key: str = ""
    """Its private key."""
    connect_certificate: str = ""
    """This peer's certificate when it connects (needed with enable_mtls)."""
    connect_private_key: str = ""
    """Its private key."""
    enable_mtls: bool = False
    """Mutual TLS: listeners also verify the connecting peer's certificate."""
    verify_name_on_connect: bool = True
    """Check that the listener's certificate names the host connected to."""


Endpoint = Annotated[str, msgspec.Meta(pattern=r"^[a-z][a-z0-9_-]*/\S+$")]
"""A Zenoh locator's shape, `<protocol>/<address>` (e.g. `tcp/127.0.0.1:7447`, `tcp/[::1]:7447`): a
missing protocol is a config error here; whether this Zenoh build speaks the protocol, Zenoh says."""


class TransportConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """`[transport]`: where this process's Zenoh session listens and connects."""

    port: Annotated[int, msgspec.Meta(ge=1, le=65535)] = 7447
    """The deployment's hub port on `host` (automatic mode: `listen` and `connect` empty)."""
    host: str = "127.0.0.1"
    """The address of the automatic endpoints. Keep the loopback unless you mean to expose the robot."""
    listen: list[Endpoint] = []
    """Explicit listen endpoints, e.g. `tcp/127.0.0.1:7447`; with `connect`, replaces the automatic mode."""
    connect: list[Endpoint] = []
    """Explicit connect endpoints."""
    multicast_scouting: bool = False
    """Zenoh multicast scouting (off: peers are found only through the endpoints)."""
    shared_memory: bool = True
    """Zenoh shared memory between processes on one host (used above about 3 KB payloads)."""
    tls: TlsConfig | None = None
    """TLS certificates; automatic endpoints then use `tls/` instead of `tcp/`."""

    @property
    def automatic(self) -> bool:
        return not self.listen and not self.connect


def transport_from_env(environ: dict[str, str] | None = None) -> TransportConfig | None:
    """The `[transport]` override from `MMR_TRANSPORT` (JSON), or None when unset.

    Raises:
        ValueError: the variable does not hold a valid transport table.
    """
    raw = (os.environ if environ is None else environ).get(ENV_VAR, "").strip()
    if not raw:
        return None
    try:
        return msgspec.json.decode(raw.encode(), type=TransportConfig)
    except msgspec.DecodeError as err:  # ValidationError is a DecodeError
        raise ValueError(f"{ENV_VAR}: not a valid [transport] table: {err}") from err


def with_overrides(config: TransportConfig, *, port: int | None = None, listen: list[str] | None = None,
                   connect: list[str] | None = None) -> TransportConfig:
    """`config` with the command-line transport options applied (None keeps a field, a list replaces
    it), checked as the file's `[transport]` is: a port beyond 1..65535 or an endpoint without its
    protocol is refused here, before any session or child process sees it. A `port` given without
    `listen` and `connect` means the automatic loopback endpoints on that port: the config's explicit
    endpoints, which would leave the port unused, are dropped.

    Raises:
        ValueError: an option's value is not valid; names the option.
    """
    if port is not None and listen is None and connect is None:
        listen, connect = [], []
    changes = {k: v for k, v in (("port", port), ("listen", listen), ("connect", connect)) if v is not None}
    if not changes:
        return config
    try:
        return msgspec.convert({**msgspec.to_builtins(config), **changes}, TransportConfig)
    except msgspec.ValidationError as err:
        what, _, where = str(err).partition(" - at `$.")
        option = where.split("`")[0].split("[")[0]
        value = changes.get(option, "")
        if option in ("listen", "connect") and "regex" in what:
            what = "an endpoint is <protocol>/<address>, e.g. tcp/127.0.0.1:7447"
        raise ValueError(f"--{option} {value}: {what}" if option else str(err)) from None


def transport_to_env(config: TransportConfig) -> str:
    """The JSON value of `MMR_TRANSPORT` that makes a child process use `config`."""
    return msgspec.json.encode(config).decode()


def zenoh_config(config: TransportConfig, listen: list[str], connect: list[str], *,
                 timestamping: bool = False) -> zenoh.Config:
    """The Zenoh config of a peer session listening on `listen` and connecting to `connect`; with
    `timestamping`, its samples carry the session's clock (what a latched publisher's cache needs)."""
    doc: dict[str, Any] = {
        "mode": "peer",
        "listen": {"endpoints": listen},
        "connect": {"endpoints": connect,
                    # re-dial a lost hub soon: the next process to take the port must be found quickly
                    "retry": {"period_init_ms": 200, "period_max_ms": 2000, "period_increase_factor": 2.0}},
        "scouting": {"multicast": {"enabled": config.multicast_scouting}},
        "transport": {"shared_memory": {"enabled": config.shared_memory}},
        "timestamping": {"enabled": {"router": timestamping, "peer": timestamping, "client": timestamping}},
    }
    if config.tls is not None:
        tls = {k: v for k, v in msgspec.structs.asdict(config.tls).items() if v != ""}
        doc["transport"]["link"] = {"tls": tls}
    return zenoh.Config.from_json5(json.dumps(doc))


Role = Literal["auto", "hub", "spoke"]


class PortInUse(RuntimeError):
    """The hub port is held by another process (a `role="hub"` session cannot open)."""


def _open(config: TransportConfig, role: Role, hub_wait: float,
          timestamping: bool = False) -> tuple[zenoh.Session, str]:
    def zconfig(listen: list[str], connect: list[str]) -> zenoh.Config:
        return zenoh_config(config, listen, connect, timestamping=timestamping)

    if not config.automatic:
        return zenoh.open(zconfig(list(config.listen), list(config.connect))), "explicit"
    proto = "tls" if config.tls is not None else "tcp"
    hub = f"{proto}/{config.host}:{config.port}"
    if role != "spoke":
        deadline = time.monotonic() + (hub_wait if role == "hub" else 0.0)
        while True:
            try:
                return zenoh.open(zconfig([hub], [])), "hub"
            except zenoh.ZError as err:
                if "in use" not in str(err):
                    raise
            if time.monotonic() >= deadline:
                break
            time.sleep(0.1)
        if role == "hub":
            raise PortInUse(f"{hub} is in use by another process (another deployment, or a component "
                            f"started by hand on the same port?)")
    return zenoh.open(zconfig([f"{proto}/{config.host}:0"], [hub])), "spoke"


class Transport:
    """A Zenoh session and everything declared on it, closed together (a context manager).

    Args:
        config: where to listen and connect (see the module docstring).
        role: automatic endpoints only: `"auto"` (components) takes the hub port when it is free,
            else connects to it; `"hub"` (the launcher) must hold the port, waiting up to `hub_wait`
            seconds for it; `"spoke"` (tools such as `mmr status`, test clients) never takes it, so a
            short-lived tool cannot leave a deployment without its hub.
        hub_wait: seconds a `"hub"` session waits for the port to be free.
        timestamping: samples carry the session's clock (needed by `latched_publisher`).
    Raises:
        PortInUse: `role="hub"` and the port stays taken.
        zenoh.ZError: the session cannot open (a bad endpoint, a TLS file missing, ...).
    """

    def __init__(self, config: TransportConfig | None = None, *, role: Role = "auto",
                 hub_wait: float = 3.0, timestamping: bool = False) -> None:
        self.config = config or TransportConfig()
        self.session, self.role = _open(self.config, role, hub_wait, timestamping)
        self._declared: list[Any] = []
        self._lock = threading.Lock()
        self._closed = False
        log.debug("zenoh session %s opened as %s", self.session.zid(), self.role)

    def publisher(self, key: str, *, block: bool = True,
                  priority: zenoh.Priority | None = None) -> zenoh.Publisher:
        """Declares a publisher on `key`; `block=True` (object streams) waits instead of dropping."""
        cc = zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
        kwargs: dict[str, Any] = {"congestion_control": cc}
        if priority is not None:
            kwargs["priority"] = priority
        return self._keep(self.session.declare_publisher(key, **kwargs))

    def subscriber(self, key: str, callback: Callable[[zenoh.Sample], Any], *,
                   history: bool = False) -> zenoh.Subscriber:
        """Declares a callback subscriber; the callback runs on a Zenoh thread and must stay short. With
        `history`, the samples latched publishers hold (`latched_publisher`; zenoh-bridge-ros2dds' for a
        ROS 2 transient-local topic such as /tf_static) are fetched too, now and from publishers that
        appear later: a subscriber that starts late, or restarts, still gets them."""
        if history:
            import zenoh.ext

            return self._keep(zenoh.ext.declare_advanced_subscriber(
                self.session, key, callback, history=zenoh.ext.HistoryConfig(detect_late_publishers=True)))
        return self._keep(self.session.declare_subscriber(key, callback))

    def latched_publisher(self, key: str, keep: int) -> Any:
        """A publisher that keeps its last `keep` samples for subscribers with `history` that come later
        (a ROS 2 transient-local topic, as zenoh-bridge-ros2dds publishes one); the session must be
        opened with `timestamping`."""
        import zenoh.ext

        return self._keep(zenoh.ext.declare_advanced_publisher(
            self.session, key, cache=zenoh.ext.CacheConfig(max_samples=keep), publisher_detection=True))

    def queryable(self, key: str, callback: Callable[[zenoh.Query], Any]) -> zenoh.Queryable:
        """Declares a queryable answering `get`s on `key` from a Zenoh thread."""
        return self._keep(self.session.declare_queryable(key, callback))

    def get(self, selector: str, *, timeout: float = 1.0) -> list[zenoh.Sample]:
        """Queries `selector` and returns the replies' samples received within `timeout` seconds."""
        out = []
        for reply in self.session.get(selector, timeout=timeout):
            if reply.ok is not None:
                out.append(reply.ok)
        return out

    def _keep(self, entity: Any) -> Any:
        with self._lock:
            if self._closed:
                entity.undeclare()
                raise RuntimeError("transport is closed")
            self._declared.append(entity)
        return entity

    def close(self, linger: float = 0.0) -> None:
        """Undeclares everything declared here (newest first), then closes the session. Idempotent.

        Args:
            linger: seconds to wait first, so that what was just published leaves: Zenoh drops what is
                still queued when the session closes.
        """
        if linger > 0.0 and not self._closed:
            time.sleep(linger)
        with self._lock:
            if self._closed:
                return
            self._closed = True
            declared, self._declared = self._declared, []
        for entity in reversed(declared):
            try:
                entity.undeclare()
            except zenoh.ZError as err:  # already gone with a dying session: nothing left to free
                log.debug("undeclare: %s", err)
        self.session.close()

    def __enter__(self) -> Transport:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def wait_for_subscribers(publishers: dict[str, zenoh.Publisher], timeout: float, *,
                         stop: threading.Event | None = None, settle: float = 0.5) -> list[str]:
    """Waits until every publisher has a subscriber, or until one has and `settle` seconds more have
    passed (a key nobody consumes, such as a ground truth, must not cost the whole wait), or `timeout`,
    or `stop`; returns the keys still without one. Tools call it before their first message, which Zenoh
    would otherwise send before the route to its subscribers exists."""
    deadline = time.monotonic() + timeout
    while not (stop is not None and stop.is_set()) and time.monotonic() < deadline:
        matched = [p.matching_status.matching for p in publishers.values()]
        if all(matched):
            return []
        if any(matched):
            deadline = min(deadline, time.monotonic() + settle)
        time.sleep(0.02)
    return [k for k, p in publishers.items() if not p.matching_status.matching]
