"""The component base: config, Zenoh session, inbound queue and worker, heartbeat, status query, clean stop.

A component is a subclass of `Component` with a config schema, run as `python -m <module> etc/<x>.toml`
or by the launcher. A minimal, complete one (an `etc/relay.toml` holds `[component] name = "relay"` and
`[relay] source = "lidar"`):

    import msgspec
    from mmr.component import Component, Rejected
    from mmr.config import ComponentConfig
    from mmr.messages import DetectedObjects

    class RelaySection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
        source: str            # generator whose objects are relayed
        min_c_type: float = 0.0  # objects below this type confidence are dropped, [0, 1]

    class RelayConfig(ComponentConfig):
        relay: RelaySection

    class Relay(Component):
        config_type = RelayConfig

        def setup(self) -> None:          # declare inputs and outputs here
            cfg = self.config.relay
            self.out = self.publisher(self.key("objects", "relay"))
            self.subscribe(self.key("objects", cfg.source), DetectedObjects, self.on_objects)

        def on_objects(self, msg: DetectedObjects, key: str) -> None:   # runs on the worker thread
            if not msg.objects:
                raise Rejected("empty", f"{key}: no objects")                # counted by reason
            keep = [o for o in msg.objects if o.c_type >= self.config.relay.min_c_type]
            self.out.put(DetectedObjects(header=msg.header, objects=keep))  # counted as published

    if __name__ == "__main__":
        raise SystemExit(Relay.main())

What the base does:
- Loads and validates the config (`mmr.config.load`); `[transport]` may be overridden by the
  `MMR_TRANSPORT` environment variable (the launcher's deployment-wide table) and then by the
  command-line options `--port`, `--listen`, `--connect` (see `load_config`).
- Zenoh callbacks only queue the raw payload. One worker thread decodes (`mmr.messages.decode`) and calls
  the handlers, `step()` (every `period` seconds when `period > 0`) and `on_idle()` (when the queue has
  been emptied after a burst), so handlers never run concurrently and need no locks.
- Each subscription's queue is bounded (`queue_size`, default `[component] queue_size`). When it is full,
  `overflow="drop"` discards the new sample and counts it in `dropped` (never silently);
  `overflow="block"` makes Zenoh's thread wait, which pushes back to BLOCK publishers (nothing lost,
  but a stalled component then stalls its inputs' senders).
- A payload that does not decode is rejected as `malformed` or `schema_version`; a handler raising
  `Rejected(reason, detail)` is counted under `reason`; any other exception from a handler is counted as
  `error <ExceptionType>` and logged with its traceback. None of them stops the component. Logs of one
  reason are rate-limited (the first few, then one in 1,000).
- Every `[component] heartbeat_period` seconds a `ComponentStatus` is published on
  `<robot>/status/<name>` (state, period, counters received/published/dropped/rejected/queued plus the
  component's own `count()`s, rejected by reason, parameters = the flattened config, pid); the same
  status answers Zenoh queries (`get`) on that key (robocomp's CommonBehavior).
- SIGINT/SIGTERM: inputs are undeclared, the queued samples processed (within `drain_timeout`),
  `teardown()` called, the session closed, exit code 0. A second signal exits at once (code 1).
  A component started by the launcher also stops when the launcher's process is gone.
"""

from __future__ import annotations

import argparse
import faulthandler
import logging
import math
import os
import signal
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, ClassVar, Generic, Literal, NamedTuple, TypeVar

import msgspec
import zenoh

from mmr import messages
from mmr.commands import port_number
from mmr.config import ComponentConfig, ConfigError, flatten, key_values, load
from mmr.messages import ComponentStatus, Header, MessageError, Odometry
from mmr.status_view import REJECTED_FROM
from mmr.transport import ENV_VAR, Transport, transport_from_env, with_overrides

M = TypeVar("M")
C = TypeVar("C", bound=ComponentConfig)

Overflow = Literal["drop", "block"]

LAUNCHER_ENV = "MMR_LAUNCHER_PID"
"""Set by the launcher in its children: a component whose launcher dies (even by SIGKILL) stops itself."""

__all__ = ["Component", "Publisher", "Rejected", "load_config", "reject_reason"]


class Rejected(ValueError):
    """Raised by a handler to reject its input: counted under `reason`, logged with `detail`."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason, self.detail = reason, detail


def _stamp_of(msg: Any) -> float | None:
    """A message's header stamp when it is a finite number, else None."""
    stamp = getattr(getattr(msg, "header", None), "stamp", None)
    return stamp if isinstance(stamp, float) and math.isfinite(stamp) else None


def worth_saying(n: int) -> bool:
    """Whether the `n`th occurrence of a recurring problem goes to the log: the first three, then every
    1000th (said, without flooding the log)."""
    return n <= 3 or n % 1000 == 0


def checked_stamp(header: Header, what: str) -> float:
    """The header's stamp, or Rejected("bad_stamp") when it is NaN or infinite: a perception time
    every output inherits, so it is checked before any work."""
    t = header.stamp
    if not math.isfinite(t):
        raise Rejected("bad_stamp", f"{what} stamp {t}")
    return t


def reject_reason(err: MessageError) -> str:
    """The rejection reason of a decoding error: `schema_version` or `malformed`."""
    return "schema_version" if "schema version" in str(err) else "malformed"


class Publisher:
    """Encodes and publishes messages on one key, counting them in the component's `published`."""

    def __init__(self, owner: Component, key: str, zpub: zenoh.Publisher, *,
                 check_objects: bool = True) -> None:
        self.key = key
        self._owner = owner
        self._zpub = zpub
        self._check_objects = check_objects

    def put(self, message: Any) -> None:
        """Encodes `message` (an `mmr.messages` struct) and publishes it. DetectedObjects are checked
        against the standard object's rules first: an object that breaks one (a confidence of 1.5, a
        NaN pose, a string where a number goes) is a bug of this component, which the MPI would reject;
        it is left out, counted in `invalid_output` and logged naming the field (a header stamp that is
        no finite number in `invalid_output_stamps`)."""
        if self._check_objects and isinstance(message, messages.DetectedObjects):
            message = self._owner._valid_objects(message)
            if message is None:
                return
        self._zpub.put(messages.encode(message))
        self._owner._counts["published"] += 1

    def put_raw(self, payload: bytes) -> None:
        """Publishes already-encoded bytes (e.g. relayed or pre-encoded payloads)."""
        self._zpub.put(payload)
        self._owner._counts["published"] += 1


class _Raw:
    """The message type of a `subscribe_raw` subscription: payloads are passed on undecoded."""


class _Subscription(Generic[M]):
    __slots__ = ("expected", "handler", "heard", "key", "overflow", "queue_size", "queued", "said_silent",
                 "type", "zsub")

    def __init__(self, key: str, kind: type[M], handler: Callable[[M, str], Any],
                 overflow: Overflow, queue_size: int, expected: bool = False) -> None:
        self.key, self.type, self.handler = key, kind, handler
        self.overflow, self.queue_size = overflow, queue_size
        self.queued = 0
        self.expected, self.heard, self.said_silent = expected, False, False
        self.zsub: zenoh.Subscriber | None = None


class Component(Generic[C]):
    """Base of every component; see the module docstring for a complete example.

    Args:
        config: the validated config (an instance of `config_type`).
        transport: an already open transport to use (and not close); by default one is opened from
            `config.transport` when the component runs.
    """

    config_type: ClassVar[type[ComponentConfig]] = ComponentConfig
    """The config schema `main()` validates the file against; subclasses set their own."""

    period: float = 0.0
    """Seconds between `step()` calls on the worker thread; 0 means event-driven (no step)."""

    drain_timeout: float = 2.0
    """Seconds, at stop, to finish processing already queued samples before they are counted dropped."""

    rejected_by_sender: ClassVar[bool] = False
    """Also count each rejected input under `rejected_from_<the last segment of its key>` (the MPI: a
    generator's own status says only what it published, so this is where its author sees a wrong frame,
    clock or schema version); the status table shows them."""

    def __init__(self, config: C, *, transport: Transport | None = None) -> None:
        self.config = config
        self.name = config.component.name
        self.robot = config.component.robot
        self.log = logging.getLogger(f"mmr.{self.name}")
        self.state = "starting"
        self.transport: Transport | None = transport
        self._own_transport = transport is None
        self._counts: dict[str, int] = {"received": 0, "published": 0, "dropped": 0, "rejected": 0}
        self._rejected: dict[str, int] = {}
        self._said: dict[tuple[str, str], int] = {}  # rejections by (reason, sender): the log's limit
        self._subs: list[_Subscription[Any]] = []
        self._items: deque[tuple[_Subscription[Any], str, bytes]] = deque()
        self._batch_left = 0  # items of the batch the worker holds that it has not dispatched yet
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._inputs_closed = False
        self._worker: threading.Thread | None = None
        self._runner: threading.Thread | None = None
        self._worker_error: BaseException | None = None
        self._status_pub: zenoh.Publisher | None = None
        self._exit_code: int | None = None
        self._started = threading.Event()
        self._parameters = flatten(config)

    # --- for subclasses ------------------------------------------------------------------------

    config_errors: ClassVar[tuple[type[Exception], ...]] = (OSError, ValueError)
    """What `prepare` raises when a file the config names cannot be used (missing, unreadable, not a
    model): `--check` fails and a start exits 2, which the launcher does not restart. Anything else
    raised there is a fault: exit 1, with its traceback."""

    def prepare(self) -> None:
        """Loads what the config names (models, galleries, scenarios): once, before `setup` (the state
        is `starting` meanwhile), and alone under `--check`, so a config naming a missing or broken file
        fails the check, and a real start exits 2 (`config_errors`) as for an invalid file."""

    def setup(self) -> None:
        """Declares subscriptions and publishers; runs once, before any input is processed."""

    def step(self) -> None:
        """Periodic work on the worker thread, every `period` seconds (when `period > 0`)."""

    def on_idle(self) -> None:
        """Called on the worker thread when the inbound queue has been emptied after a burst."""

    def teardown(self) -> None:
        """Releases the component's own resources; runs once at stop, after the last input."""

    def extra_counters(self) -> dict[str, int]:
        """More counters for the heartbeat (e.g. a core's own counts); called from the heartbeat thread."""
        return {}

    def key(self, *parts: str) -> str:
        """`<robot>/<parts...>`: a key expression of this robot."""
        return "/".join((self.robot, *parts))

    def subscribe(self, key: str, message_type: type[M], handler: Callable[[M, str], Any], *,
                  overflow: Overflow = "drop", queue_size: int | None = None, expected: bool = False,
                  latched: bool = False) -> None:
        """Subscribes to `key`: payloads are decoded as `message_type` and passed to
        `handler(message, key)` on the worker thread. See the module docstring for `overflow`. An
        `expected` input (a sensor stream that always flows) that has sent nothing `[component]
        silent_after` seconds after the start is said in the log, once, naming the key, and counted in
        `silent_inputs`: the usual sign of a wrong key or a publisher that is not running. A `latched`
        input (a ROS 2 transient-local topic, /tf_static) also gets what its publishers sent before
        this component started (`Transport.subscriber(history=True)`)."""
        if overflow not in ("drop", "block"):
            raise ValueError(f"overflow {overflow!r} is not 'drop' or 'block'")
        sub = _Subscription(key, message_type, handler, overflow,
                            queue_size or self.config.component.queue_size, expected)
        self._subs.append(sub)
        sub.zsub = self._transport().subscriber(key, lambda sample: self._enqueue(sub, sample),
                                                history=latched)

    def subscribe_raw(self, key: str, handler: Callable[[bytes, str], Any], *, overflow: Overflow = "drop",
                      queue_size: int | None = None, expected: bool = False, latched: bool = False) -> None:
        """Subscribes to `key` for payloads that are not mmr messages (ROS 2 CDR from a bridge, a vendor's
        format): `handler(payload, key)` gets the bytes on the worker thread, with the same queue,
        overflow, counters and rejection handling as `subscribe`; decoding is the handler's job (raise
        `Rejected` for a payload it cannot read)."""
        self.subscribe(key, _Raw, handler, overflow=overflow, queue_size=queue_size,  # type: ignore[arg-type]
                       expected=expected, latched=latched)

    def publisher(self, key: str, *, block: bool = True, check_objects: bool = True) -> Publisher:
        """A publisher on `key`; `block=True` (BLOCK congestion control) for object streams.
        `check_objects=False`: the DetectedObjects put are not checked (a forwarder of others' objects)."""
        zpub = self._transport().publisher(key, block=block)
        return Publisher(self, key, zpub, check_objects=check_objects)

    def count(self, name: str, n: int = 1) -> int:
        """Adds `n` to the counter `name`, shown in the heartbeat's counters; returns its new value."""
        value = self._counts[name] = self._counts.get(name, 0) + n
        return value

    def reject(self, reason: str, detail: str = "", key: str | None = None) -> None:
        """Counts one rejected input under `reason` (and, with `rejected_by_sender`, under the sender of
        `key`) and logs it (rate-limited)."""
        n = self._rejected.get(reason, 0) + 1
        self._rejected[reason] = n
        self._counts["rejected"] += 1
        said = n
        if key is not None and self.rejected_by_sender:
            sender = key.rsplit("/", 1)[-1]
            self.count(f"{REJECTED_FROM}{sender}")
            # the log's rate limit per sender too: a new sensor's first mistakes are logged, whatever
            # another sender's went before
            said = self._said[(reason, sender)] = self._said.get((reason, sender), 0) + 1
        if worth_saying(said):
            self.log.warning("rejected (%s, %d so far): %s", reason, n, detail or reason)

    def _valid_objects(self, msg: messages.DetectedObjects) -> messages.DetectedObjects | None:
        """`msg` without the objects that break the standard object's rules (counted, logged; a header
        stamp that is no finite number is counted and logged too); None when no object is left of a
        message that had some."""
        from mpi.errors import InvalidObject
        from mpi.objects import validate

        kept = []
        for o in msg.objects:
            try:
                validate(o.id, o.c_id, o.type, o.c_type, o.pose, o.pose_err, o.t, o.source)
            except InvalidObject as err:
                if worth_saying(n := self.count("invalid_output")):
                    self.log.error("an object this component made is not published (%d so far): %s; the "
                                   "MPI would reject it", n, err)
                continue
            kept.append(o)
        if not isinstance(msg.header.stamp, (int, float)) or not math.isfinite(msg.header.stamp):
            if worth_saying(self.count("invalid_output_stamps")):  # its objects carry their own times
                self.log.error("a DetectedObjects with header stamp %r: stamp it with the perception time",
                               msg.header.stamp)
        if len(kept) == len(msg.objects):
            return msg
        return msgspec.structs.replace(msg, objects=kept) if kept else None

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def stop(self) -> None:
        """Asks the component to stop (thread- and signal-safe); `run()` then returns 0."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()

    def fail(self, err: BaseException, what: str) -> None:
        """Stops the component as failed (state `failed`, `run()` returns 1): for work of its own that
        cannot go on (call it from an except block; the traceback goes to the log)."""
        self._worker_error = err
        self.log.critical("%s failed:\n%s", what, traceback.format_exc())
        self.stop()

    # --- status ------------------------------------------------------------------------------

    def status(self) -> ComponentStatus:
        """The current `ComponentStatus` (what the heartbeat publishes)."""
        counts = dict(self._counts)
        counts["queued"] = len(self._items) + self._batch_left
        silent = sum(sub.said_silent and not sub.heard for sub in self._subs)
        if silent:
            counts["silent_inputs"] = silent
        try:
            counts.update(self.extra_counters())
        except Exception as err:  # a status must never fail because of a counter
            self.log.debug("extra_counters: %s", err)
        return ComponentStatus(
            component=self.name, state=self.state, t=time.time(), period=float(self.period),
            counters=counts, rejected=dict(self._rejected),
            parameters=self._parameters, pid=os.getpid(),
        )

    def _heartbeat(self) -> None:
        if self._status_pub is not None:
            try:
                self._status_pub.put(messages.encode(self.status()))
            except zenoh.ZError as err:
                self.log.debug("heartbeat: %s", err)

    def _on_query(self, query: zenoh.Query) -> None:
        try:
            query.reply(self.key("status", self.name), messages.encode(self.status()))
        except zenoh.ZError as err:
            self.log.debug("status query: %s", err)

    # --- the inbound queue and the worker -----------------------------------------------------

    def _enqueue(self, sub: _Subscription[Any], sample: zenoh.Sample) -> None:
        sub.heard = True
        item = (sub, str(sample.key_expr), sample.payload.to_bytes())
        with self._cond:
            if sub.queued >= sub.queue_size:
                if sub.overflow == "drop" or self._inputs_closed:
                    self._counts["dropped"] += 1
                    return
                self._counts["blocked"] = self._counts.get("blocked", 0) + 1
                while sub.queued >= sub.queue_size and not self._inputs_closed:
                    self._cond.wait(0.1)
                if self._inputs_closed:
                    self._counts["dropped"] += 1
                    return
            sub.queued += 1
            self._items.append(item)
            if len(self._items) == 1:
                self._cond.notify_all()

    def _take(self, timeout: float) -> deque[tuple[_Subscription[Any], str, bytes]]:
        with self._cond:
            if not self._items and not self._stop.is_set():
                self._cond.wait(timeout)
            batch, self._items = self._items, deque()
            self._batch_left = len(batch)
            if batch:
                for sub in self._subs:
                    sub.queued = 0
                self._cond.notify_all()  # room again for blocked producers
            return batch

    def _dispatch(self, sub: _Subscription[Any], key: str, payload: bytes) -> None:
        self._counts["received"] += 1
        if sub.type is _Raw:
            message: Any = payload
        else:
            try:
                message = messages.decode(payload, sub.type)
            except MessageError as err:
                self.reject(reject_reason(err), f"{key}: {err}", key)
                return
        self._handled(lambda: sub.handler(message, key), key, f"handler of {sub.key}")

    def _handled(self, work: Callable[[], Any], key: str, what: str) -> None:
        """Runs a handler's `work` on an input from `key`: a `Rejected` is counted under its reason, any
        other exception as the rejection "error <type>" (`reject_error`)."""
        try:
            work()
        except Rejected as err:
            self.reject(err.reason, f"{key}: {err.detail or err.reason}", key)
        except Exception as err:
            self.reject_error(err, what, key)

    def reject_error(self, err: Exception, what: str, key: str) -> None:
        """Counts an unexpected exception of `what` on an input from `key` as the rejection
        "error <type>", with the traceback in the log for its first three; call it from an except block."""
        reason = f"error {type(err).__name__}"
        if self._rejected.get(reason, 0) < 3:
            self.log.error("%s failed on %s:\n%s", what, key, traceback.format_exc())
        self.reject(reason, f"{key}: {err}", key)

    def _work(self) -> None:
        try:
            next_step = time.monotonic() + self.period if self.period > 0 else float("inf")
            drain_until = float("inf")
            while True:
                now = time.monotonic()
                if self._stop.is_set():
                    drain_until = min(drain_until, now + self.drain_timeout)
                    if now >= drain_until:
                        break
                batch = self._take(max(0.0, min(next_step - now, 0.2)))
                for sub, key, payload in batch:
                    self._batch_left -= 1
                    if time.monotonic() > drain_until:
                        self._counts["dropped"] += 1
                        continue
                    self._dispatch(sub, key, payload)
                if batch and not self._items:
                    self._call(self.on_idle)
                if self.period > 0 and time.monotonic() >= next_step:
                    self._call(self.step)
                    next_step = max(next_step + self.period, time.monotonic())
                if self._stop.is_set() and self._inputs_closed and not self._items and not batch:
                    break
            with self._cond:  # what arrived after the drain deadline is lost: count it
                self._counts["dropped"] += len(self._items)
                self._items.clear()
        except BaseException as err:  # a bug in the base itself: make it visible and stop
            self.fail(err, "the worker thread")

    def _call(self, fn: Callable[[], Any]) -> None:
        try:
            fn()
        except Exception:
            if worth_saying(n := self.count("errors")):
                self.log.error("%s failed (%d errors so far):\n%s", fn.__name__, n, traceback.format_exc())

    # --- running -----------------------------------------------------------------------------

    def _transport(self) -> Transport:
        if self.transport is None:
            self.transport = Transport(self.config.transport)
        return self.transport

    def run(self) -> int:
        """Runs until `stop()` or SIGINT/SIGTERM; returns the exit code (0 clean, 1 failed, 2 a file the
        config names cannot be loaded)."""
        if threading.current_thread() is threading.main_thread():
            self._install_signals()
        code = 1
        try:
            code = self._run()
        finally:
            self._exit_code = code
            self._started.set()
        return code

    def _run(self) -> int:
        transport = self._transport()
        status_key = self.key("status", self.name)
        self._status_pub = transport.publisher(status_key, block=False)
        transport.queryable(status_key, self._on_query)
        self._heartbeat()
        # Taken out of the environment, as systemd's sd_listen_fds does with its variables: a process this
        # component starts is not the launcher's child and would take the launcher for gone at once.
        launcher = int(os.environ.pop(LAUNCHER_ENV, "0") or 0)
        code = self._prepared(self.log.critical)
        if code == 0:
            try:
                self.setup()
            except Exception as err:
                self.log.critical("setup failed: %s\n%s", err, traceback.format_exc())
                code = 1
        if code:
            self.state = "failed"
            self._heartbeat()
            time.sleep(0.5)  # a just-opened session may not know its subscribers yet: say it twice
            self._heartbeat()
            self._close(linger=0.2)
            return code
        self.state = "running"
        self.log.info("running: %s (zenoh %s, %s)", status_key, transport.session.zid(), transport.role)
        self._worker = threading.Thread(target=self._work, name=f"{self.name}-worker", daemon=True)
        self._worker.start()
        self._heartbeat()
        self._started.set()
        running_since = time.monotonic()
        while not self._stop.wait(self.config.component.heartbeat_period):
            self._say_silent_inputs(time.monotonic() - running_since)
            self._heartbeat()
            if launcher and os.getppid() != launcher:
                self.log.warning("the launcher (pid %d) is gone: stopping", launcher)
                self.stop()
        failed = self._worker_error is not None
        self.state = "failed" if failed else "stopping"
        self._heartbeat()
        for sub in self._subs:  # no new inputs; the worker drains what is queued
            if sub.zsub is not None:
                try:
                    sub.zsub.undeclare()
                except zenoh.ZError:
                    pass
                sub.zsub = None
        with self._cond:
            self._inputs_closed = True
            self._cond.notify_all()
        self._worker.join(self.drain_timeout + 5.0)
        if not failed:
            self._call(self.teardown)
        self._heartbeat()
        self._close(linger=0.2)  # the last publications and the final heartbeat leave
        self.log.info("stopped: received %d, published %d, dropped %d, rejected %s",
                      self._counts["received"], self._counts["published"], self._counts["dropped"],
                      self._rejected or 0)
        return 1 if failed else 0

    def _say_silent_inputs(self, running_for: float) -> None:
        after = self.config.component.silent_after
        if not after or running_for < after:
            return
        for sub in self._subs:
            if sub.expected and not sub.heard and not sub.said_silent:
                sub.said_silent = True
                self.log.warning("nothing on %s in %.0f s since the start: is its publisher running, and "
                                 "is the key right? (counted in silent_inputs)", sub.key, running_for)

    def _close(self, linger: float = 0.0) -> None:
        if self._own_transport and self.transport is not None:
            self.transport.close(linger=linger)

    def _install_signals(self) -> None:
        def handler(signum: int, _frame: Any) -> None:
            if self._stop.is_set():
                os.write(2, f"{self.name}: second {signal.Signals(signum).name}, exiting now\n".encode())
                os._exit(1)
            self.stop()
        signal.signal(signal.SIGINT, handler)
        signal.signal(signal.SIGTERM, handler)

    def _prepared(self, say: Callable[[str], None]) -> int:
        """Runs `prepare`; the exit code its outcome means: 0, 2 for `config_errors` (told to `say`),
        1 for any other exception (logged with its traceback)."""
        try:
            self.prepare()
        except self.config_errors as err:  # a file the config names cannot be loaded: not restarted
            say(f"the component cannot start with this config: {err}")
            return 2
        except Exception as err:
            self.log.critical("prepare failed: %s\n%s", err, traceback.format_exc())
            return 1
        self._parameters = flatten(self.config)  # what prepare() made of it (the simulator's MMR_SIM_*)
        return 0

    def start(self) -> Component[C]:
        """Runs the component on a background thread (tests, embedding); returns once it is running."""
        self._runner = threading.Thread(target=self.run, name=f"{self.name}-main", daemon=True)
        self._runner.start()
        self._started.wait(30.0)
        return self

    def join(self, timeout: float | None = None) -> int | None:
        """Waits for a `start()`ed component to finish; returns its exit code (None if still running)."""
        if self._runner is not None:
            self._runner.join(timeout)
        return self._exit_code

    def __enter__(self) -> Component[C]:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
        self.join(30.0)

    # --- the command line ----------------------------------------------------------------------

    @classmethod
    def main(cls, argv: Sequence[str] | None = None) -> int:
        """`python -m <module> CONFIG [--set TABLE.KEY=VALUE ...] [--port N] [--listen EP] [--connect EP]
        [--log-level L] [--check]`.

        Exit codes: 0 stopped cleanly, 1 failed (setup, transport, crash), 2 invalid config."""
        doc = (cls.__doc__ or "").strip().splitlines()
        parser = argparse.ArgumentParser(prog=f"python -m {cls.__module__.removesuffix('.__main__')}",
                                         description=doc[0] if doc else None)
        parser.add_argument("config", type=Path, help="the component's TOML config (etc/<name>.toml)")
        parser.add_argument("--set", action="append", default=[], metavar="TABLE.KEY=VALUE", dest="settings",
                            help="replace one setting of the file, validated with it (a TOML value: "
                                 "--set input.ros2_key=\"scan\"); repeatable")
        add_transport_options(parser)
        parser.add_argument("--log-level", help="overrides [component] log_level")
        parser.add_argument("--check", action="store_true",
                            help="validate the config, build the component and load what the config "
                                 "names (models, scenarios), then exit (0: fine, 2: bad config)")
        args = parser.parse_args(argv)
        try:
            config = load_config(args.config, cls.config_type, port=args.port, listen=args.listen,
                                 connect=args.connect, settings=args.settings)
        except (ConfigError, ValueError) as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        level = (args.log_level or config.component.log_level).upper()
        # A crash in a native core (OpenCV, PCL, a pybind11 module) then leaves every thread's Python
        # stack in the component's log instead of a bare SIGSEGV in the launcher's table.
        faulthandler.enable(file=sys.stderr, all_threads=True)
        logging.basicConfig(level=level, stream=sys.stderr,
                            format="%(asctime)s %(levelname)s %(name)s: %(message)s")
        try:
            component = cls(config)
        except Exception as err:
            logging.getLogger(f"mmr.{config.component.name}").critical(
                "cannot create the component: %s\n%s", err, traceback.format_exc())
            return 1
        if args.check:
            code = component._prepared(lambda what: print(f"error: {args.config}: {what}", file=sys.stderr))
            if code:
                return code
            c = config.component
            print(f"{args.config}{CHECK_OK}{cls.__name__}, status on {c.robot}/status/{c.name})")
            return 0
        try:
            return component.run()
        except zenoh.ZError as err:
            component.log.critical("zenoh: %s", err)
            return 1


CHECK_OK = ": ok ("
"""What `--check` prints after the config's path when the config is fine (`mmr launch --check` looks
for it)."""


class WorkerInput(NamedTuple):
    """One input of a sensor worker. Its component subscribes `<robot>/<key>` and publishes what
    `handle(message)` returns; `mmr experiment paper --in-process` feeds the simulator's stream of that
    key to the same `handle`, so the two are wired alike by construction."""

    key: str
    """Relative to the robot, e.g. `sensors/laser/front` or `odom`."""
    kind: type
    """The message type the payloads decode to."""
    handle: Callable[[Any], Any]
    """The worker's method: None, one DetectedObjects or a list of them to publish (see `outputs`)."""
    queue_size: int | None = None
    """Bound of the subscription's queue; None: `[component] queue_size`."""


def outputs(result: Any) -> Sequence[messages.DetectedObjects]:
    """A worker's answer (None, one DetectedObjects or a list of them) as a sequence."""
    if result is None:
        return ()
    if isinstance(result, messages.DetectedObjects):
        return (result,)
    return result


class WorkerComponent(Component[C]):
    """A component whose work is a worker's (the object `mmr experiment paper --in-process` also runs).
    `prepare` builds `worker` (`make_worker`); `setup` publishes on `<robot>/objects/<generator>` (the
    worker's `config.output.generator`) and subscribes each of the worker's `inputs()` (`WorkerInput`),
    passing what its handler returns to `publish`; the worker's `counts` join the heartbeat's counters."""

    worker: Any
    out: Publisher

    def make_worker(self) -> Any:
        """The worker for this config (its models loaded): what the handlers delegate to."""
        raise NotImplementedError

    def prepare(self) -> None:
        self.worker = self.make_worker()

    held_for_odometry: ClassVar[int] = 8
    """Sensor messages that the worker refused as `no_odometry` but that are newer than the robot's newest
    pose wait for their odometry (over Zenoh two keys keep no order between them: a frame may come before
    the poses of its instant, at the start of a replay above all); beyond this many, the oldest is refused
    as `no_odometry` after all, and so are those still waiting when the component stops."""
    odometry_wait: ClassVar[float] = 1.0
    """Seconds of stamp time ahead of the newest pose within which a message waits for its odometry."""

    def setup(self) -> None:
        self.out = self.publisher(self.key("objects", self.worker.config.output.generator), block=True)
        self._held: deque[tuple[Any, Callable[[Any], Any], str]] = deque()
        for put in self.worker.inputs():
            self.subscribe(self.key(put.key), put.kind, self._feeding(put.handle, put.kind is not Odometry),
                           queue_size=put.queue_size)

    def _feeding(self, handle: Callable[[Any], Any], may_wait: bool) -> Callable[[Any, str], None]:
        def feed(msg: Any, key: str) -> None:
            if may_wait and self._held:
                self._expire_held(msg)
            if may_wait and self._held and self._ahead_of_odometry(msg):
                self._hold(msg, handle, key)  # behind the ones already waiting: their order is kept
                return
            try:
                result = handle(msg)
            except Rejected as err:
                if not (may_wait and err.reason == "no_odometry" and self._ahead_of_odometry(msg)):
                    raise
                self._hold(msg, handle, key)
                return
            self.publish(result)
            self._release_held()  # an odometry message may have brought the poses they wait for

        return feed

    def _ahead_of_odometry(self, msg: Any) -> bool:
        """Whether `msg` is newer than the worker's newest pose, by at most `odometry_wait` (its pose may
        still come; a message far ahead has a wrong stamp, and waits for nothing)."""
        poses = getattr(self.worker, "poses", None)
        stamp = _stamp_of(msg)
        if poses is None or stamp is None:
            return False
        return poses.empty or 0.0 < stamp - poses.latest_t <= self.odometry_wait

    def _hold(self, msg: Any, handle: Callable[[Any], Any], key: str) -> None:
        self._held.append((msg, handle, key))
        self.count("waited_for_odometry")
        while len(self._held) > self.held_for_odometry:
            self._refuse_oldest_held()

    def _expire_held(self, newer: Any) -> None:
        """Refuses the waiting messages more than `odometry_wait` older than `newer`: their odometry is not
        coming (a driver that stopped)."""
        stamp = _stamp_of(newer)
        while stamp is not None and self._held and self._held[0][0].header.stamp < stamp - self.odometry_wait:
            self._refuse_oldest_held()

    def _refuse_oldest_held(self) -> None:
        msg, _, key = self._held.popleft()
        self.reject("no_odometry", f"{key}: t={msg.header.stamp}: no odometry came for it", key)

    def teardown(self) -> None:
        while self._held:  # their odometry never came: said as what they are
            self._refuse_oldest_held()

    def _release_held(self) -> None:
        while self._held and not self._ahead_of_odometry(self._held[0][0]):
            msg, handle, key = self._held.popleft()
            self._handled(lambda msg=msg, handle=handle: self.publish(handle(msg)), key, f"handler of {key}")

    def publish(self, result: Any) -> None:
        for msg in outputs(result):
            self.out.put(msg)

    def extra_counters(self) -> dict[str, int]:
        worker = getattr(self, "worker", None)  # None until prepare has built it
        return dict(worker.counts) if worker is not None else {}


def add_transport_options(parser: argparse.ArgumentParser) -> None:
    """Adds `--port`, `--listen`, `--connect` (overriding `[transport]`) to a command's parser."""
    parser.add_argument("--port", type=port_number, help="hub port of the automatic loopback endpoints")
    parser.add_argument("--listen", action="append", metavar="ENDPOINT", help="explicit listen endpoint")
    parser.add_argument("--connect", action="append", metavar="ENDPOINT", help="explicit connect endpoint")


def load_config(path: str | Path, schema: type[C], *, environ: dict[str, str] | None = None,
                port: int | None = None, listen: list[str] | None = None,
                connect: list[str] | None = None, settings: Sequence[str] = ()) -> C:
    """Loads a component config with `settings` (`--set TABLE.KEY=VALUE` strings) laid over the file and
    validated with it, then applies the transport overrides in order: the `MMR_TRANSPORT` environment
    variable replaces `[transport]` as a whole; `port`, `listen`, `connect` (the command-line options)
    replace those fields.

    Raises:
        ConfigError: the file, with `settings`, does not fit `schema`.
        ValueError: a setting is not KEY=VALUE, or `MMR_TRANSPORT` is not a valid transport table.
    """
    overrides = key_values(settings, "--set", "input.ros2_key=\"scan\"")
    config = load(path, schema, overrides, why=" ".join(f"--set {s}" for s in settings))
    from_env = transport_from_env(environ)
    if from_env is not None and "transport" in overrides:
        raise ValueError(f"--set transport...: {ENV_VAR} (the launcher's deployment-wide [transport]) "
                         "replaces [transport]; use the deployment's [transport], or --port, --listen, "
                         "--connect")
    transport = with_overrides(from_env or config.transport, port=port,
                               listen=list(listen) if listen else None,
                               connect=list(connect) if connect else None)
    return msgspec.structs.replace(config, transport=transport)
