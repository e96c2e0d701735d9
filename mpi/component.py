"""The MPI component: detected objects in over Zenoh, the fusion core, the fused set and its events out.

    python -m mpi etc/mpi.toml

Subscribes `<robot>/objects/*` (DetectedObjects; more keys, e.g. other robots' streams, in
`[mpi] inputs`), feeds every object to `mpi.Integrator` (settings: the `[fusion]` table), and publishes
`FusedSet` on `<robot>/mpi/objects` and `FusedEvents` on `<robot>/mpi/events`.

Coalescing: every object is processed and counted one by one, but the fused set is published once per
burst: when the inbound queue has been emptied (`on_idle`), or after `max_coalesce` inputs within one
long burst. At a paced rate every input is its own burst, so each one gets its FusedSet at once; at
saturation one FusedSet carries the result of many inputs (its `header.seq` is the number of inputs
processed so far). The burst's events go out together in one FusedEvents, every one of them in the
core's order (with `fold_updates`, repeated updates of one object within a burst are folded into its
latest state, at the place of the last).
The whole set is also re-published every `republish_period` seconds for late joiners.

Rejected inputs are counted by reason in the status (`invalid c_type`, `invalid pose`, `frame`,
`malformed`, `schema_version`, ...); objects the core drops as too old are counted in `mpi_dropped_old`.
Forgetting without input runs on the clock named by `[mpi] clock` (see `MpiSection`).
"""

from __future__ import annotations

import math
import secrets
import time
from typing import Annotated, Literal

import msgspec

from mmr.component import Component, Rejected, worth_saying
from mmr.config import ComponentConfig, KeyExpr
from mmr.messages import (
    DetectedObjects,
    FusedEvent,
    FusedEvents,
    FusedObjectMsg,
    FusedSet,
    Header,
    Odometry,
)
from mpi import Event, FusedObject, Integrator, InvalidObject
from mpi.settings import FusionSettings

__all__ = ["Mpi", "MpiConfig", "MpiSection", "fused_to_msg"]


class MpiSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """`[mpi]`: the component's keys, frame, clock and publishing policy."""

    inputs: list[KeyExpr] = msgspec.field(default_factory=lambda: ["objects/*"])
    """Key expressions of DetectedObjects streams, relative to `<robot>/` (wildcards allowed)."""
    extra_inputs: list[KeyExpr] = msgspec.field(default_factory=list)
    """Absolute key expressions of more streams (other robots', fixed sensors'), e.g. `other/objects/*`."""
    objects_key: KeyExpr = "mpi/objects"
    """Where the fused set is published, relative to `<robot>/`."""
    events_key: KeyExpr = "mpi/events"
    """Where the change events are published, relative to `<robot>/`."""
    frame: str = "world"
    """The fused frame: inputs in any other frame are rejected (reason `frame`)."""
    clock: Literal["odom", "wall", "inputs"] = "odom"
    """What drives forgetting without input: "odom" the stamps of `clock_key` messages (the robot's or
    the simulation's clock: replays stay deterministic), "wall" time.time() every `tick_period` (for
    sensors stamping wall-clock time), "inputs" nothing beyond the inputs' own times."""
    clock_key: KeyExpr = "odom"
    """The Odometry stream whose stamps are the clock (clock = "odom"), relative to `<robot>/`."""
    clock_timeout: Annotated[float, msgspec.Meta(gt=0.0)] = 2.0
    """Wall seconds without a `clock_key` message after which the MPI has no clock until the next one:
    `[fusion] max_future` is not checked meanwhile, so an odometry driver that stops does not stop
    fusion of the sensors that go on."""
    tick_period: Annotated[float, msgspec.Meta(gt=0.0, le=60.0)] = 0.1
    """Seconds between the component's periodic steps (wall-clock ticks, republishing)."""
    republish_period: Annotated[float, msgspec.Meta(ge=0.0)] = 1.0
    """Seconds between re-publications of an unchanged fused set (late joiners); 0 turns them off."""
    max_coalesce: Annotated[int, msgspec.Meta(ge=1)] = 1000
    """Inputs after which a fused set is published even within a burst (bounds the latency)."""
    fold_updates: bool = False
    """False: FusedEvents carry every event of the core, one per iteration (a fused output per input, as
    the paper counts them). True: repeated updates of one object within a burst are folded into its
    latest state (fewer, larger-grained events for consumers that only want the state)."""
    queue_size: Annotated[int, msgspec.Meta(ge=1)] = 1_000_000
    """Bound of the input queue, in messages; overflow is dropped and counted (`dropped`)."""


class MpiConfig(ComponentConfig):
    mpi: MpiSection = msgspec.field(default_factory=MpiSection)
    fusion: FusionSettings = msgspec.field(default_factory=FusionSettings)
    """The fusion core's settings (see `mpi.settings.FusionSettings`; defaults: the literal algorithm)."""


def fused_to_msg(o: FusedObject) -> FusedObjectMsg:
    return FusedObjectMsg(id=o.id, c_id=o.c_id, type=o.type, c_type=o.c_type, pose=tuple(o.pose),
                          pose_err=tuple(o.pose_err), t=o.t, source=o.source, uid=o.uid,
                          sources=list(o.sources))


def event_to_msg(e: Event) -> FusedEvent:
    """One of the core's events as published; a removal carries no object, only why (and into what)."""
    if e.kind == "removed":
        return FusedEvent(kind="removed", uid=e.uid, reason=e.reason, into=e.into or 0)
    return FusedEvent(kind=e.kind, uid=e.uid, object=fused_to_msg(e.object))  # type: ignore[arg-type]


class Mpi(Component[MpiConfig]):
    """The Multimodal Perception Integrator component."""

    config_type = MpiConfig
    rejected_by_sender = True  # "rejected 39 (frame 39) from sonar 39": whose objects they were

    def __init__(self, config: MpiConfig, **kwargs: object) -> None:
        super().__init__(config, **kwargs)  # type: ignore[arg-type]
        self.settings: FusionSettings = config.fusion
        self.integrator = Integrator.from_settings(self.settings)
        self.run_id = secrets.randbits(62) + 1  # FusedSet.run: uids start again at each start
        self.period = config.mpi.tick_period
        self._msgs: dict[int, tuple[FusedObject, FusedObjectMsg]] = {}  # uid -> converted message
        # events until the next publication (None: an entry moved to the end by a later state)
        self._events: list[FusedEvent | tuple[str, int, FusedObject] | None] = []
        self._open_events: dict[int, int] = {}  # uid -> index in _events of its created/updated event
        self._dirty = False
        self._inputs = 0  # objects processed (valid or not)
        self._since_publish = 0
        self._stamp = -math.inf  # newest perception time seen
        self._clock_seen: float | None = None  # monotonic time of the latest clock message
        self._last_publish = 0.0

    def setup(self) -> None:
        cfg = self.config.mpi
        self.out_set = self.publisher(self.key(cfg.objects_key))
        self.out_events = self.publisher(self.key(cfg.events_key))
        keys = [self.key(k) for k in cfg.inputs] + list(cfg.extra_inputs)
        for key in keys:
            self.subscribe(key, DetectedObjects, self.on_objects, queue_size=cfg.queue_size)
        if cfg.clock == "odom":
            self.subscribe(self.key(cfg.clock_key), Odometry, self.on_clock, queue_size=1000)
        self.log.info("fusing %s in frame %s; settings %s", keys, cfg.frame, self.settings)

    # --- inputs ----------------------------------------------------------------------------------

    def on_objects(self, msg: DetectedObjects, key: str) -> None:
        if msg.header.frame_id != self.config.mpi.frame:
            self.reject("frame", f"{key}: frame {msg.header.frame_id!r}, the MPI fuses in "
                                 f"{self.config.mpi.frame!r} ({len(msg.objects)} objects)", key)
            self.count("objects", len(msg.objects))
            return
        if not math.isfinite(msg.header.stamp):  # the objects carry their own times: they are still fused
            if worth_saying(self.count("bad_header_stamps")):
                self.log.warning("%s: header stamp %s is not finite (the %d objects' own times are used; "
                                 "counted in bad_header_stamps)", key, msg.header.stamp, len(msg.objects))
        integrator = self.integrator
        for obj in msg.objects:
            self._inputs += 1
            try:
                integrator.process(obj)
            except InvalidObject as err:
                self.reject(f"invalid {err.reason}", f"{key}: object from {obj.source!r}: {err}", key)
                continue
            except Exception as err:  # a fault of the core on one object must not lose the others
                self.reject_error(err, f"fusion of an object from {obj.source!r}", key)
                self._take_core_events()  # what it did before the fault (forgetting) is published
                continue
            if obj.t > self._stamp:
                self._stamp = obj.t
            self._take_core_events()
        self.count("objects", len(msg.objects))
        self._since_publish += len(msg.objects)
        if self._since_publish >= self.config.mpi.max_coalesce:
            self._publish()

    def on_clock(self, msg: Odometry, key: str) -> None:
        now = msg.header.stamp
        if not math.isfinite(now):
            raise Rejected("invalid clock", f"{key}: stamp {now} is not finite")
        self._clock_seen = time.monotonic()
        self._tick(now)

    def _tick(self, now: float) -> None:
        integrator = self.integrator
        integrator.tick(now)
        self.count("ticks")
        self._stamp = settled_stamp(self._stamp, now, integrator)
        if integrator.events:
            self._take_core_events()
            self._publish()

    def _take_core_events(self) -> None:
        """Takes the core's events of its last call, once: its list is emptied, so that a fault before
        the core's next call (which starts a new one) cannot take them again."""
        events, self.integrator.events = self.integrator.events, []
        self._take_events(events)

    def _take_events(self, events: list[Event]) -> None:
        """Collects the core's events until the next publication, all of them in the core's order. With
        `[mpi] fold_updates`, an object's later state within one burst replaces its earlier one
        ("created" then "updated" becomes one "created" with the latest state; "updated" twice, one
        "updated") and moves to the end: a consumer still sees every creation, every removal and each
        object's latest state, in the order the core produced them."""
        if not events:
            return
        self._dirty = True
        pending = self._events
        fold = self.config.mpi.fold_updates
        open_ = self._open_events  # stays empty without folding
        for e in events:
            if e.kind == "removed":
                open_.pop(e.uid, None)
                self._msgs.pop(e.uid, None)
                pending.append(event_to_msg(e))
                continue
            if not fold:
                pending.append((e.kind, e.uid, e.object))  # type: ignore[arg-type]
                continue
            index = open_.get(e.uid)
            kind = e.kind
            if index is not None:
                kind = pending[index][0]  # type: ignore[index]  # a "created" stays a "created"
                pending[index] = None  # type: ignore[call-overload]
            open_[e.uid] = len(pending)
            pending.append((kind, e.uid, e.object))  # type: ignore[arg-type]

    def _event_messages(self) -> list[FusedEvent]:
        out = []
        for e in self._events:
            if e is None:
                continue
            if isinstance(e, FusedEvent):
                out.append(e)
            else:
                kind, uid, obj = e
                cached = self._msgs.get(uid)
                if cached is None or cached[0] is not obj:
                    cached = self._msgs[uid] = (obj, fused_to_msg(obj))
                out.append(FusedEvent(kind=kind, uid=uid, object=cached[1]))
        self._events = []
        self._open_events.clear()
        return out

    # --- outputs ---------------------------------------------------------------------------------

    def on_idle(self) -> None:
        if self._dirty or self._since_publish:
            self._publish()

    def step(self) -> None:
        cfg = self.config.mpi
        if cfg.clock == "wall":
            self._tick(time.time())
        elif self._clock_seen is not None and time.monotonic() - self._clock_seen > cfg.clock_timeout:
            self.integrator.clear_clock()
            self._clock_seen = None
            self.log.warning("no %s for %.1f s: fusing without a clock until it is back", cfg.clock_key,
                             cfg.clock_timeout)
        if cfg.republish_period > 0 and time.monotonic() - self._last_publish >= cfg.republish_period:
            self._publish(events=False)

    def fused_set(self) -> FusedSet:
        """The current fused set as a message (objects in set order, oldest first)."""
        msgs = self._msgs
        objects = []
        for o in self.integrator.objects:
            cached = msgs.get(o.uid)
            if cached is None or cached[0] is not o:
                cached = msgs[o.uid] = (o, fused_to_msg(o))
            objects.append(cached[1])
        stamp = self._stamp if math.isfinite(self._stamp) else 0.0
        return FusedSet(header=Header(stamp=stamp, frame_id=self.config.mpi.frame, seq=self._inputs),
                        iteration=self.integrator.iteration, objects=objects, run=self.run_id)

    def _publish(self, events: bool = True) -> None:
        fused = self.fused_set()
        if events and self._events:
            batch = self._event_messages()
            self.out_events.put(FusedEvents(header=fused.header, iteration=fused.iteration, events=batch,
                                            run=fused.run))
            self.count("events", len(batch))
        self.out_set.put(fused)
        self.count("fused_sets")
        self._dirty = False
        self._since_publish = 0
        self._last_publish = time.monotonic()

    def extra_counters(self) -> dict[str, int]:
        c = self.integrator.counters
        return {"fused_objects": len(self.integrator), **{f"mpi_{k}": v for k, v in c.items()}}

    def teardown(self) -> None:
        if self._dirty or self._events:
            self._publish()



def settled_stamp(stamp: float, now: float, integrator: Integrator) -> float:
    """The fused set's newest perception time after a tick at `now`: one that an input from a far future
    (beyond `max_future`) set falls back to the newest kept object's, or to `now` (the MPI component and
    the offline re-fusion of a recording share it, so both stamp their sets alike)."""
    if stamp > now + integrator.max_future:
        return max((o.t for o in integrator.objects), default=now)
    return stamp
