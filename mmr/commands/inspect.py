"""`mmr inspect`: look at a DSR graph, a running one (joined through its snapshot queryable) or a JSON file.

    mmr inspect tree                     the RT tree from the root, with poses in metres
    mmr inspect nodes [--type T]         one line per node
    mmr inspect node NAME_OR_ID          a node's attributes (type code, writer) and edges
    mmr inspect watch [--duration S]     changes as they happen
    mmr inspect export FILE              the graph as a DSR JSON file
    mmr inspect import FILE              a DSR JSON file's nodes and edges into the graph (with
                                         --file G.json: merged into G.json, which is rewritten)
    mmr inspect serve [--host H] [--http-port P]   the read-only web viewer

Source (before or after the action): `--file G.json`, or a running graph: `--config etc/dsr_bridge.toml`
(its [transport] and [dsr] graph), `--graph NAME`, `--port N` / `--connect EP`. `--json` prints
machine-readable output. `serve` binds 127.0.0.1:8770 by default (`--host`, `--http-port`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

from mmr.commands import key_segment, non_negative_number, port_number, port_number_or_any, positive_number


def _add_source(p: argparse.ArgumentParser, sub: bool) -> None:
    """The source options, on `inspect` and again on each action (so they may come before or after it;
    on the actions they default to SUPPRESS so as not to overwrite a value given before the action)."""
    d = (lambda v: argparse.SUPPRESS) if sub else (lambda v: v)
    src = p.add_argument_group("source")
    src.add_argument("--file", default=d(None),
                     help="a DSR JSON file, or a graph-store agent's SQLite store (read only), instead of a "
                          "running graph")
    src.add_argument("--config", default=d(None),
                     help="a config with [transport] and [dsr] (e.g. etc/dsr_bridge.toml)")
    src.add_argument("--graph", default=d(None), type=key_segment,
                     help="graph name (default: the config's, else 'world')")
    src.add_argument("--port", type=port_number,
                     default=d(None), help="the deployment's loopback hub port (7447)")
    src.add_argument("--connect", action="append", default=d(None), metavar="ENDPOINT",
                     help="explicit Zenoh endpoint to connect to")
    src.add_argument("--agent-id", type=int, default=d(None),
                     help="this tool's agent id in the graph (default: 4000 + pid %% 96)")
    src.add_argument("--join-timeout", type=non_negative_number, default=d(2.0),
                     help="seconds to wait for the graph")
    p.add_argument("--json", action="store_true", default=d(False), help="machine-readable output")


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("inspect", help="inspect a DSR graph (running, or a JSON file)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_source(p, sub=False)
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)

    def action(name: str, help_: str) -> argparse.ArgumentParser:
        a = sub.add_parser(name, help=help_)
        _add_source(a, sub=True)
        return a

    action("tree", "the RT tree with poses in the root frame")
    action("nodes", "list nodes").add_argument("--type", help="only nodes of this type")
    action("node", "one node's attributes and edges").add_argument("node", help="node name or id")
    w = action("watch", "print changes as they happen")
    w.add_argument("--duration", type=non_negative_number, default=0.0,
                   help="stop after this many seconds (0: Ctrl-C)")
    action("export", "write the graph as DSR JSON").add_argument("path")
    action("import", "insert a DSR JSON file's nodes and edges into the graph (with --file: merge them "
                     "into that file, which is rewritten)").add_argument("path")
    s = action("serve", "the read-only web viewer")
    s.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    s.add_argument("--http-port", type=port_number_or_any, default=8770,
                   help="TCP port of the viewer (0: any free one)")
    s.add_argument("--refresh", type=positive_number, default=0.2,
                   help="seconds between live updates")
    s.add_argument("--duration", type=non_negative_number, default=0.0,
                   help="stop after this many seconds (0: Ctrl-C)")
    p.set_defaults(handler=run)


class _Source:
    """The graph to inspect: a file, or a participant joined to a running graph."""

    def __init__(self, args: argparse.Namespace) -> None:
        from mmr.dsr import dsrjson

        self.participant = None
        self.transport = None
        self.joined = True
        self.where = ""
        self.file = args.file
        self.store = False
        if args.file:
            from mmr.dsr.store import is_store, read_store

            self.store = is_store(args.file)  # the agent's SQLite store: read as it is, never written
            read = read_store if self.store else dsrjson.read
            self.graph = read(args.file, agent_id=args.agent_id or 0)
            self.where = str(args.file)
            return
        from mmr.config import load
        from mmr.dsr.participant import DsrSection, Participant
        from mmr.transport import Transport, TransportConfig, with_overrides

        tconf, graph_name = TransportConfig(), "world"
        if args.config:
            from agents.dsr_bridge.agent import BridgeConfig
            cfg = load(args.config, BridgeConfig)
            tconf, graph_name = cfg.transport, cfg.dsr.graph
        if args.connect:  # checked as a config's endpoints are
            tconf = with_overrides(TransportConfig(), listen=["tcp/127.0.0.1:0"], connect=list(args.connect))
        elif args.port:
            tconf = with_overrides(tconf, port=args.port)
        graph_name = args.graph or graph_name
        agent_id = args.agent_id if args.agent_id is not None else 4000 + os.getpid() % 96
        self.transport = Transport(tconf)
        self.participant = Participant(self.transport.session, DsrSection(
            graph=graph_name, agent_id=agent_id, join_timeout=args.join_timeout))
        self.graph = self.participant.graph
        self.joined = bool(self.participant.joined)
        self.where = f"graph {graph_name!r} ({', '.join(tconf.connect) or f'port {tconf.port}'})"
        if not self.joined and args.action in ("watch", "serve"):
            print(f"warning: no participant of {self.where} answered within {args.join_timeout:g} s; "
                  "waiting for it", file=sys.stderr)

    def close(self) -> None:
        if self.participant is not None:
            self.participant.close()
        if self.transport is not None:
            self.transport.close()


def _fmt_value(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}" if abs(v) < 1e5 else f"{v:.3f}"  # a stamp (1.4e9 s) to the millisecond
    if isinstance(v, list):
        return "[" + ", ".join(_fmt_value(x) for x in v) + "]"
    if isinstance(v, bytes):
        return v.hex()
    return str(v)


def _tree(graph: Any, as_json: bool) -> int:
    from mmr.dsr.graph import RT, DsrError
    from mmr.dsr.rt import RTTree

    rt = RTTree(graph)
    root = graph.root()
    if root is None:
        print("error: the graph has no root node", file=sys.stderr)
        return 1
    children: dict[int, list[int]] = {}
    for e in graph.edges(type=RT):
        children.setdefault(e.src, []).append(e.dst)
    rows: list[dict[str, Any]] = []
    shown: set[int] = set()  # replicas that raced may leave an RT cycle: each node is shown once

    def walk(nid: int, depth: int) -> None:
        if nid in shown:
            return
        shown.add(nid)
        n = graph.get_node(nid)
        try:
            (x, y, z), (rx, ry, rz) = rt.pose(root.id, nid)
            pose = [round(float(v), 4) + 0.0 for v in (x, y, z, rx, ry, rz)]  # + 0.0: no "-0.000"
        except DsrError:
            pose = None
        rows.append({"depth": depth, "id": str(nid), "name": n.name, "type": n.type, "pose": pose})
        for c in sorted(children.get(nid, []), key=lambda c: graph.get_node(c).name):
            walk(c, depth + 1)

    walk(root.id, 0)
    if as_json:
        print(json.dumps(rows))
        return 0
    for r in rows:
        pose = ""
        if r["pose"] is not None and r["depth"] > 0:
            x, y, z, _, _, yaw = r["pose"]
            pose = f"  x={x:.3f} y={y:.3f} z={z:.3f} m  yaw={yaw:.3f}"
        print(f"{'  ' * r['depth']}{r['name']} ({r['type']}){pose}")
    return 0


def _nodes(graph: Any, type_: str | None, as_json: bool) -> int:
    nodes = sorted(graph.nodes(type_), key=lambda n: (n.type, n.name))
    if as_json:
        print(json.dumps([{"id": str(n.id), "name": n.name, "type": n.type, "agent_id": n.agent_id,
                           "attributes": len(n.attrs)} for n in nodes]))
        return 0
    print(f"{'id':>20}  {'type':<16} {'name':<28} attrs")
    for n in nodes:
        print(f"{n.id:>20}  {n.type:<16} {n.name:<28} {len(n.attrs)}")
    print(f"{len(nodes)} node(s)")
    return 0


def _node(graph: Any, which: str, as_json: bool, where: str) -> int:
    from mmr.dsr.view import _json_value

    key: int | str = int(which) if which.isdigit() else which
    n = graph.find_node(key)
    if n is None:
        print(f"error: no node {which!r} in {where}", file=sys.stderr)
        return 1
    edges = graph.edges(n.id)
    if as_json:
        print(json.dumps({
            "id": str(n.id), "name": n.name, "type": n.type, "agent_id": n.agent_id,
            "attributes": {k: {"type": a.code, "value": _json_value(a.code, a.value), "agent_id": a.agent_id,
                               "t": a.t} for k, a in sorted(n.attrs.items())},
            "edges": [{"src": str(e.src), "dst": str(e.dst), "type": e.type,
                       "attributes": {k: {"type": a.code, "value": a.value} for k, a in e.attrs.items()}}
                      for e in edges]}))
        return 0
    print(f"{n.name}  type={n.type}  id={n.id}  agent={n.agent_id}")
    for k, a in sorted(n.attrs.items()):
        print(f"  {k:<24} ({a.code}) {_fmt_value(a.value)}   [agent {a.agent_id}]")
    for e in edges:
        other = e.dst if e.src == n.id else e.src
        arrow = "->" if e.src == n.id else "<-"
        on = graph.find_node(other)
        print(f"  {arrow} {e.type} {on.name if on else other}")
        for k, a in sorted(e.attrs.items()):
            print(f"       {k:<22} ({a.code}) {_fmt_value(a.value)}")
    return 0


def _watch(graph: Any, duration: float) -> int:
    names: dict[int, str] = {n.id: n.name for n in graph.nodes()}

    def name(nid: int) -> str:
        n = graph.find_node(nid)
        if n is not None:
            names[nid] = n.name
        return names.get(nid, str(nid))

    def say(text: str) -> None:
        print(f"{time.strftime('%H:%M:%S')} {text}", flush=True)

    graph.node_updated.connect(lambda nid, t: say(f"node {name(nid)} ({t}) updated"))
    graph.node_deleted.connect(lambda nid, t: say(f"node {names.get(nid, nid)} ({t}) deleted"))
    graph.node_attrs_updated.connect(lambda nid, attrs: say(f"node {name(nid)}: {', '.join(attrs)}"))
    graph.edge_updated.connect(lambda s, d, t: say(f"edge {name(s)} -{t}-> {name(d)} updated"))
    graph.edge_attrs_updated.connect(lambda s, d, t, attrs: say(f"edge {name(s)} -{t}-> {name(d)}: "
                                                                 f"{', '.join(attrs)}"))
    graph.edge_deleted.connect(lambda s, d, t: say(f"edge {name(s)} -{t}-> {name(d)} deleted"))
    graph.node_attr_deleted.connect(lambda nid, attr: say(f"node {name(nid)}: {attr} removed"))
    graph.edge_attr_deleted.connect(lambda s, d, t, attr: say(f"edge {name(s)} -{t}-> {name(d)}: {attr} "
                                                              "removed"))
    say(f"watching graph {graph.name!r}: {len(graph)} nodes")
    _wait(duration)
    return 0


def _confirm(source: _Source, ids: set[int], timeout: float) -> int | None:
    """Reads the graph back from the peers until one has every node in `ids`; its agent id, or None."""
    from mmr.dsr.ops import DeltaBatch, NodeOp, decode

    transport = source.participant.transport  # type: ignore[union-attr]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for payload in transport.query_snapshot(min(2.0, max(0.1, deadline - time.monotonic()))):
            msg = decode(payload)
            if isinstance(msg, DeltaBatch):
                alive = {op.id for op in msg.ops if isinstance(op, NodeOp) and op.alive}
                if ids <= alive:
                    return msg.sender
        time.sleep(0.1)
    return None


def _wait(duration: float) -> None:
    deadline = time.monotonic() + duration if duration > 0 else float("inf")
    try:
        while time.monotonic() < deadline:
            time.sleep(min(0.2, max(0.0, deadline - time.monotonic())))
    except KeyboardInterrupt:
        pass


def run(args: argparse.Namespace) -> int:
    from mmr.config import ConfigError
    from mmr.dsr import dsrjson
    from mmr.dsr.graph import DsrError
    from mmr.dsr.store import StoreError

    try:
        source = _Source(args)
    except (dsrjson.DsrJsonError, ConfigError, DsrError, StoreError, OSError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    g = source.graph
    if source.participant is not None and not source.joined and args.action not in ("watch", "serve"):
        print(f"error: no participant of {source.where} answered within {args.join_timeout:g} s "
              "(is the graph-store agent running? --port/--connect/--graph)", file=sys.stderr)
        source.close()
        return 1
    try:
        if args.action == "tree":
            return _tree(g, args.json)
        if args.action == "nodes":
            return _nodes(g, args.type, args.json)
        if args.action == "node":
            return _node(g, args.node, args.json, source.where)
        if args.action == "watch":
            return _watch(g, args.duration)
        if args.action == "export":
            dsrjson.write(g, args.path)
            print(f"wrote {len(g)} nodes to {args.path}")
            return 0
        if args.action == "import":
            if source.file and source.store:
                print(f"error: {source.file} is a graph-store agent's store: import into the running graph "
                      "(--config, --port), or into a JSON file", file=sys.stderr)
                return 2
            loaded = dsrjson.load_into(g, dsrjson.read_json(args.path), args.path)
            if source.file:
                dsrjson.write(g, source.file)
            else:
                source.participant.replica.flush()  # type: ignore[union-attr]
                who = _confirm(source, set(loaded.ids), timeout=max(5.0, args.join_timeout))
                if who is None:
                    print(f"error: sent, but no participant of {source.where} confirmed the imported nodes",
                          file=sys.stderr)
                    return 1
                print(f"confirmed by agent {who}")
            print(f"imported {loaded.nodes} nodes and {loaded.edges} edges from {args.path}")
            return 0
        if args.action == "serve":
            from mmr.dsr.viewer import ViewerServer
            server = ViewerServer(g, args.host, args.http_port, refresh_period=args.refresh).start()
            print(f"viewer on {server.url} (read-only; Ctrl-C to stop)", flush=True)
            _wait(args.duration)
            server.stop()
            return 0
        return 2
    except (dsrjson.DsrJsonError, DsrError, StoreError, OSError, json.JSONDecodeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    finally:
        source.close()
