"""The graph-store agent: the MPI's events and the robot's odometry into the DSR graph, persisted.

It holds the graph's persistent replica (SQLite WAL, `[dsr] store`): on start it restores it, joins the
other participants, makes sure the root node and the robot's node exist, and rebuilds its uid -> node
map from the nodes' `obj_uid`. Then, on the component base's worker thread:

- `<robot>/mpi/events` (FusedEvents): `created` makes a node (see `mapping.py`), `updated` changes its
  attributes and RT edge in place (an update for an unknown uid creates it), `removed` deletes it;
- `<robot>/mpi/objects` (FusedSet, the whole set): the graph is reconciled with it (nodes of objects
  the set lacks are deleted, missing ones created), so a restart or lost events heal; a set older than
  the latest events is skipped;
- `<robot>/odom` (Odometry): the robot node's RT edge from the root follows the pose;
- every `[dsr] commit_period` seconds the store is committed with the last MPI iteration fully written as
  mark `mpi_iteration`; the Ack that follows on `dsr/<graph>/ack/<agent_id>` says so.

Invalid objects (NaN, confidences out of [0, 1]) are rejected by reason; the rest of the message goes on.
With `[viewer] enabled`, the agent also serves the read-only web viewer on `host:port`.
"""

from __future__ import annotations

from typing import Annotated

import msgspec

from agents.dsr_bridge.mapping import InvalidObject, attributes, check, node_type, rt_of
from mmr.component import Component, Rejected
from mmr.config import ComponentConfig, KeyExpr, OptionalKeyExpr
from mmr.dsr.graph import DsrError
from mmr.dsr.participant import DsrSection, Participant
from mmr.messages import FusedEvents, FusedObjectMsg, FusedSet, Odometry

DEFAULT_NODE_TYPES = ["person", "chair", "table", "sofa", "bed", "plant", "bottle", "cup", "tv", "laptop",
                      "door", "desk", "bench", "toilet", "refrigerator", "book", "clock", "backpack"]


class BridgeSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """`[bridge]`: what the agent reads and how it names things in the graph."""

    events: KeyExpr = "mpi/events"
    """Key (after `<robot>/`) of the MPI's FusedEvents."""
    objects: OptionalKeyExpr = "mpi/objects"
    """Key (after `<robot>/`) of the MPI's whole fused set (FusedSet), used to reconcile the graph with it:
    nodes of objects the set no longer has are deleted, objects missing from the graph are created (after a
    restart of the agent or of the MPI, or lost events). Empty: events only."""
    odom: OptionalKeyExpr = "odom"
    """Key (after `<robot>/`) of the robot's Odometry; empty: no robot pose."""
    root_name: str = "world"
    """Name of the root node (type `root`), the fused frame the MPI's poses are in."""
    robot_name: str = "robot"
    """Name of the robot's own node."""
    robot_type: str = "omnirobot"
    """Type of the robot's node (`omnirobot` or `differentialrobot` in DSR)."""
    node_types: list[str] = msgspec.field(default_factory=lambda: list(DEFAULT_NODE_TYPES))
    """Object types that get a node of their own type; others get `fallback_type`."""
    fallback_type: str = "object"
    """Node type of objects whose type is not in `node_types`."""
    stats_period: float = 0.5
    """Seconds between updates of the graph's counters in the heartbeat."""


class ViewerSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """`[viewer]`: the read-only web viewer served by the agent."""

    enabled: bool = False
    host: str = "127.0.0.1"
    """Address to bind; keep the loopback unless the robot's network is trusted."""
    port: Annotated[int, msgspec.Meta(ge=0, le=65535)] = 8770
    """TCP port of the viewer (0: any free port, logged at start)."""
    refresh_period: float = 0.2
    """Seconds between live updates pushed to the browser."""


class BridgeConfig(ComponentConfig):
    dsr: DsrSection
    bridge: BridgeSection = msgspec.field(default_factory=BridgeSection)
    viewer: ViewerSection = msgspec.field(default_factory=ViewerSection)


class DsrBridge(Component[BridgeConfig]):
    """Graph-store agent: fused objects and odometry into the replicated, persisted DSR graph."""

    config_type = BridgeConfig

    def setup(self) -> None:
        cfg = self.config.bridge
        self.period = cfg.stats_period
        assert self.transport is not None
        self.viewer = None
        self.dsr = Participant(self.transport.session, self.config.dsr)
        try:
            self._setup()
        except Exception:
            self.teardown()
            raise

    def _setup(self) -> None:
        cfg = self.config.bridge
        g = self.dsr.graph
        self.count("restored_registers", self.dsr.restored)
        root = g.root()
        self.root_node = root.id if root is not None else g.insert_node("root", cfg.root_name, {"level": 0})
        robot = g.id_of(cfg.robot_name)
        if robot is None:
            robot = g.insert_node(cfg.robot_type, cfg.robot_name)
            g.insert_or_assign_rt(self.root_node, robot, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        self.robot_node = robot
        self.uids: dict[int, int] = {}
        for node in g.nodes():
            uid = node.get("obj_uid")
            if uid is not None:
                self.uids[uid] = node.id
        self.iteration = -1  # the MPI iteration of the latest events processed in this run
        self._reconciled_away: set[int] = set()  # uids deleted because a set lacked them before their event
        # the MPI run whose uids self.uids maps (FusedSet.run; 0: not known), kept with the store
        self.mpi_run = self.dsr.durable_marks.get("mpi_run", 0)
        self._past_runs: set[int] = set()
        if self.config.viewer.enabled:
            from mmr.dsr.viewer import ViewerServer
            v = self.config.viewer
            self.viewer = ViewerServer(g, v.host, v.port, refresh_period=v.refresh_period).start()
            self.log.info("viewer on http://%s:%d/", v.host, self.viewer.port)
        self.subscribe(self.key(cfg.events), FusedEvents, self.on_events, overflow="block")
        if cfg.objects:
            self.subscribe(self.key(cfg.objects), FusedSet, self.on_set)
        if cfg.odom:
            self.subscribe(self.key(cfg.odom), Odometry, self.on_odom)

    def _write(self, uid: int, obj: FusedObjectMsg) -> bool:
        """Creates or updates the node of object `uid`; True if it was created."""
        g = self.dsr.graph
        cfg = self.config.bridge
        nid = self.uids.get(uid)
        created = nid is None or nid not in g
        if created:
            ntype = node_type(obj.type, cfg.node_types, cfg.fallback_type)
            name = f"{ntype}_{uid}"
            if name in g:  # a stale node of that name (e.g. from before a restart): replace it
                g.delete_node(name)
            nid = g.insert_node(ntype, name, attributes(obj))
            self.uids[uid] = nid
        else:
            g.update_node_attrs(nid, attributes(obj))  # type: ignore[arg-type]
        translation, rotation = rt_of(obj)
        g.insert_or_assign_rt(self.root_node, nid, translation, rotation)  # type: ignore[arg-type]
        return created

    def _follow_run(self, run: int) -> bool:
        """Whether a message of MPI run `run` is to be used. A new run means the MPI restarted and its
        uids began again: the nodes of the previous run's objects would be overwritten by other objects
        of the same uid, so they are removed, and the new run's events and sets write what it has. A
        message of a run before that (a late one) is not used."""
        if run == self.mpi_run or run == 0:
            return True
        if run in self._past_runs:
            self.count("old_run")
            return False
        if self.mpi_run != 0:  # with no run known (a new store, or nodes joined from peers) nodes stay
            g = self.dsr.graph
            gone = [nid for nid in self.uids.values() if nid in g]
            for nid in gone:
                g.delete_node(nid)
            self.log.warning("the MPI restarted (run %x after %x): the %d objects of its last run removed",
                             run, self.mpi_run, len(gone))
            self.count("mpi_restarts")
            self._past_runs.add(self.mpi_run)
            self.uids.clear()
        # the new run counts its iterations from 1, whatever came before (even messages of no run)
        self._reconciled_away.clear()
        self.iteration = -1
        self.mpi_run = run
        self.dsr.mark("mpi_run", run)
        return True

    def on_set(self, msg: FusedSet, key: str) -> None:
        """Reconciles the graph with the MPI's whole set, unless the set is older than the latest events."""
        if not self._follow_run(msg.run):
            return
        if msg.iteration < self.iteration:
            self.count("sets_stale")
            return
        g = self.dsr.graph
        present = set()
        for obj in msg.objects:
            present.add(obj.uid)
            if obj.uid in self.uids and self.uids[obj.uid] in g:
                continue
            try:
                check(obj)
            except InvalidObject as err:
                self.reject(err.reason, f"{key}: {err.detail}")
                continue
            self._write(obj.uid, obj)
            self.count("reconciled_created")
        for uid in [u for u in self.uids if u not in present]:
            nid = self.uids.pop(uid)
            if nid in g:
                g.delete_node(nid)
                self.count("reconciled_removed")
                if len(self._reconciled_away) > 10_000:
                    self._reconciled_away.clear()
                self._reconciled_away.add(uid)
        self.count("sets")

    def on_events(self, msg: FusedEvents, key: str) -> None:
        if not self._follow_run(msg.run):
            return
        g = self.dsr.graph
        bad: list[InvalidObject] = []
        for ev in msg.events:
            nid = self.uids.get(ev.uid)
            if ev.kind == "removed":
                if nid is None or nid not in g:
                    self.uids.pop(ev.uid, None)
                    if ev.uid in self._reconciled_away:  # a set without it came first: no error
                        self._reconciled_away.discard(ev.uid)
                        self.count("removed_by_set_first")
                        continue
                    self.reject("unknown uid", f"{key}: removed uid {ev.uid} has no node")
                    continue
                g.delete_node(nid)
                del self.uids[ev.uid]
                self.count("nodes_removed")
                continue
            obj = ev.object
            if obj is None:
                self.reject("missing object", f"{key}: {ev.kind} event for uid {ev.uid} without an object")
                continue
            try:
                check(obj)
            except InvalidObject as err:
                bad.append(err)
                continue
            self.count("nodes_created" if self._write(ev.uid, obj) else "nodes_updated")
        self.count("events", len(msg.events))
        self.iteration = msg.iteration
        self.dsr.mark("mpi_iteration", msg.iteration)
        for err in bad:
            self.reject(err.reason, f"{key}: {err.detail}")
        if bad and len(bad) == len(msg.events):
            raise Rejected("no valid events", f"{key}: iteration {msg.iteration}")

    def on_odom(self, msg: Odometry, key: str) -> None:
        import math
        if not all(math.isfinite(v) for v in (msg.x, msg.y, msg.yaw)):
            raise Rejected("invalid odometry", f"{key}: pose ({msg.x}, {msg.y}, {msg.yaw}) is not finite")
        g = self.dsr.graph
        try:
            g.insert_or_assign_rt(self.root_node, self.robot_node, [msg.x * 1000.0, msg.y * 1000.0, 0.0],
                                  [0.0, 0.0, msg.yaw])
            g.update_node_attrs(self.robot_node, {"odom_timestamp": float(msg.header.stamp)})
        except DsrError as err:
            raise Rejected("graph", str(err)) from None
        self.count("odometry")

    def step(self) -> None:
        st = self.dsr.replica.stats
        self._counts["dsr_nodes"] = len(self.dsr.graph)
        self._counts["dsr_ops_sent"] = st.ops_sent
        self._counts["dsr_ops_received"] = st.ops_received
        self._counts["dsr_committed"] = self.dsr.store.committed if self.dsr.store else 0
        self._counts["dsr_pending"] = self.dsr.graph.pending
        if st.agent_id_clashes:
            self._rejected["dsr agent_id clash"] = st.agent_id_clashes
        for reason, n in st.rejected.items():
            self._rejected[f"dsr {reason}"] = n

    def teardown(self) -> None:
        if self.viewer is not None:
            self.viewer.stop()
        self.dsr.close()
