"""DSR's JSON file format: import into a graph and export from one.

    {"DSRModel": {"symbols": {"<id>": {"id": <id>, "name": ..., "type": ...,
        "attribute": {"<name>": {"type": <code>, "value": ...}},
        "links": [{"src": <id>, "dst": <id>, "label": <edge type>, "linkAttribute": {...}}]}}}}

Real files write ids and uint64 values sometimes as strings, sometimes as numbers, and older ones type the
root node `world`; reading accepts all of these (a `world` node becomes type `root`, keeping its name).
Writing puts ids as strings (JSON readers in browsers lose precision above 2^53) and each node's
`agent_id`, which DSR's readers ignore. Errors name the place in the file: `symbols/<id>/attribute/<name>`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, NamedTuple

from mmr.dsr.graph import RT, DsrError, Graph, Typed
from mmr.dsr.types import AttrTypeError, coerce_json_value, to_json_value


class DsrJsonError(ValueError):
    """A DSR JSON file that cannot be read; the message names the file and the place in it."""


def _id(value: Any, where: str) -> int:
    if isinstance(value, bool):
        raise DsrJsonError(f"{where}: id {value!r} is not an integer")
    if isinstance(value, str) and value.strip().isdigit():
        value = int(value)
    if not isinstance(value, int) or not 0 <= value < 2**64:
        raise DsrJsonError(f"{where}: id {value!r} is not a uint64 (a number or a string of digits)")
    return value


def _attrs(raw: Any, where: str) -> dict[str, Typed]:
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise DsrJsonError(f"{where}: expected an object of attributes, got {type(raw).__name__}")
    out = {}
    for name, spec in raw.items():
        w = f"{where}/{name}"
        if not isinstance(spec, dict) or "type" not in spec or "value" not in spec:
            raise DsrJsonError(f"{w}: expected {{\"type\": <code>, \"value\": ...}}")
        try:
            code = int(spec["type"]) if isinstance(spec["type"], str) else spec["type"]
            out[name] = Typed(code, coerce_json_value(code, spec["value"]))
        except (AttrTypeError, ValueError) as err:
            raise DsrJsonError(f"{w}: {err}") from None
    return out


def parse(data: Any, source: str = "<json>") -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(nodes, edges) of a DSR JSON document, validated: ids as ints, attributes as `Typed` values."""
    try:
        symbols = data["DSRModel"]["symbols"]
    except (KeyError, TypeError):
        raise DsrJsonError(f"{source}: not a DSR file (no DSRModel.symbols)") from None
    if not isinstance(symbols, dict):
        raise DsrJsonError(f"{source}: DSRModel.symbols must be an object keyed by node id")
    nodes, edges = [], []
    named: dict[str, str] = {}  # node name -> the key of the symbol that has it
    for key, sym in symbols.items():
        where = f"{source}: symbols/{key}"
        if not isinstance(sym, dict):
            raise DsrJsonError(f"{where}: expected an object")
        nid = _id(sym.get("id", key), f"{where}/id")
        if str(key).strip().isdigit() and int(key) != nid:  # else its edges would seem to point nowhere
            raise DsrJsonError(f"{where}/id: id {nid} differs from the symbol's key {key}")
        ntype = sym.get("type")
        if not isinstance(ntype, str) or not ntype:
            raise DsrJsonError(f"{where}/type: missing or not a string")
        name = sym.get("name", "")
        if not isinstance(name, str):
            raise DsrJsonError(f"{where}/name: not a string")
        if name and name in named:
            raise DsrJsonError(f"{where}/name: {name!r} is also the name of symbols/{named[name]}; "
                               f"node names are unique")
        named[name] = str(key)
        creator = sym.get("agent_id")  # this project's exports say who made a node; DSR's files do not
        if creator is not None and (isinstance(creator, bool) or not isinstance(creator, int) or creator < 0):
            raise DsrJsonError(f"{where}/agent_id: {creator!r} is not an agent id (a non-negative integer)")
        nodes.append({"id": nid, "name": name, "type": "root" if ntype == "world" else ntype,
                      "attrs": _attrs(sym.get("attribute"), f"{where}/attribute"), "creator": creator})
        links = sym.get("links", [])
        if not isinstance(links, list):
            raise DsrJsonError(f"{where}/links: expected a list")
        for i, link in enumerate(links):
            lw = f"{where}/links/{i}"
            if not isinstance(link, dict):
                raise DsrJsonError(f"{lw}: expected an object")
            label = link.get("label")
            if not isinstance(label, str) or not label:
                raise DsrJsonError(f"{lw}/label: missing or not a string")
            edges.append({"src": _id(link.get("src", nid), f"{lw}/src"),
                          "dst": _id(link.get("dst"), f"{lw}/dst"),
                          "type": label, "attrs": _attrs(link.get("linkAttribute"), f"{lw}/linkAttribute"),
                          "where": lw})
    ids = {n["id"] for n in nodes}
    for e in edges:
        for end in ("src", "dst"):
            if e[end] not in ids:
                raise DsrJsonError(f"{e['where']}/{end}: edge to missing node {e[end]}")
    return nodes, edges


class Loaded(NamedTuple):
    """What `load_into` put into the graph: how many nodes and edges, and the ids of the nodes."""

    nodes: int
    edges: int
    ids: frozenset[int]


def _check_rt_tree(edges: list[dict[str, Any]], source: str) -> None:
    """The file's RT edges must form a tree: one RT parent per node, and no cycle."""
    parent: dict[int, int] = {}
    for e in edges:
        if e["type"] != RT:
            continue
        if e["dst"] in parent:
            raise DsrJsonError(f"{source}: node {e['dst']} has two RT parents ({parent[e['dst']]} and "
                               f"{e['src']}); the RT edges must form a tree")
        parent[e["dst"]] = e["src"]
    rooted: set[int] = set()  # nodes known to reach a node without an RT parent: each is walked once
    for start in parent:
        walked: set[int] = set()
        cur = start
        while cur in parent and cur not in rooted:
            if cur in walked:
                raise DsrJsonError(f"{source}: the RT edges form a cycle through node {cur}")
            walked.add(cur)
            cur = parent[cur]
        rooted |= walked


def load_into(graph: Graph, data: Any, source: str = "<json>", *, keep_creators: bool = False) -> Loaded:
    """Inserts a DSR JSON document's nodes and edges (with their ids) into `graph`; with
    `keep_creators`, each new node says the agent the file names as its creator (a file read to be
    looked at), else `graph`'s agent made it (an import into a running graph)."""
    nodes, edges = parse(data, source)
    _check_rt_tree(edges, source)
    for n in nodes:
        if graph.id_of(n["id"]) is not None:
            graph.update_node_attrs(n["id"], n["attrs"])
        elif graph.is_dead(n["id"]):
            raise DsrJsonError(f"{source}: node {n['id']} was deleted in this graph (ids are never reused)")
        else:
            try:
                graph.insert_node(n["type"], n["name"], n["attrs"], node_id=n["id"],
                                  creator=n["creator"] if keep_creators else None)
            except DsrError as err:  # e.g. its name is another node's in this graph
                raise DsrJsonError(f"{source}: symbols/{n['id']}: {err}") from None
    for e in edges:
        graph.insert_or_assign_edge(e["src"], e["dst"], e["type"], e["attrs"])
    return Loaded(len(nodes), len(edges), frozenset(n["id"] for n in nodes))


def read_json(path: str | Path) -> Any:
    """The parsed JSON of a file; DsrJsonError naming it when it cannot be read or is no JSON."""
    p = Path(path)
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except OSError as err:
        raise DsrJsonError(f"{p}: {err.strerror}") from None
    except json.JSONDecodeError as err:
        raise DsrJsonError(f"{p}: not JSON: {err}") from None
    except UnicodeDecodeError as err:
        raise DsrJsonError(f"{p}: not a text (UTF-8) file: {err.reason} at byte {err.start}") from None
    except RecursionError:
        raise DsrJsonError(f"{p}: nested too deeply to be a DSR graph") from None


def read(path: str | Path, agent_id: int = 0) -> Graph:
    """A graph holding the contents of a DSR JSON file."""
    data = read_json(path)
    graph = Graph(agent_id)
    load_into(graph, data, str(path), keep_creators=True)
    graph.take_outbox()
    return graph


def _attrs_json(attrs: dict[str, Any]) -> dict[str, Any]:
    return {n: {"type": a.code, "value": to_json_value(a.code, a.value)} for n, a in sorted(attrs.items())}


def dump(graph: Graph) -> dict[str, Any]:
    symbols: dict[str, Any] = {}
    with graph.lock:
        for node in sorted(graph.nodes(), key=lambda n: n.id):
            links = [{"src": str(e.src), "dst": str(e.dst), "label": e.type,
                      "linkAttribute": _attrs_json(e.attrs)}
                     for e in sorted(graph.edges(node.id), key=lambda e: (e.dst, e.type)) if e.src == node.id]
            symbols[str(node.id)] = {"id": str(node.id), "name": node.name, "type": node.type,
                                     "agent_id": node.agent_id, "attribute": _attrs_json(node.attrs),
                                     "links": links}
    return {"DSRModel": {"symbols": symbols}}


def write(graph: Graph, path: str | Path) -> None:
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(json.dumps(dump(graph), indent=2))
    tmp.replace(p)
