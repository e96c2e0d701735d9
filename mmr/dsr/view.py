"""The JSON view of a graph that the web viewer draws (and `mmr inspect` prints): nodes, edges, and the
fused objects placed in the root frame with their uncertainty (as the paper's Figure 3 shows them).

Ids and uint64 values above 2^53 are written as strings (a browser's numbers lose them otherwise).
"""

from __future__ import annotations

from typing import Any

from mmr.dsr.graph import DsrError, Graph
from mmr.dsr.rt import RTTree
from mmr.dsr.types import AttrType

ROBOT_TYPES = ("omnirobot", "differentialrobot", "robot")
_SAFE = 2**53


def _json_value(code: int, value: Any) -> Any:
    if code == AttrType.BYTE_VECTOR:
        return list(value)
    if code == AttrType.UINT64 and value >= _SAFE:
        return str(value)
    if code == AttrType.UINT64_VECTOR:
        return [str(v) if v >= _SAFE else v for v in value]
    return value


def graph_view(graph: Graph, rt: RTTree | None = None) -> dict[str, Any]:
    rt = rt or RTTree(graph)
    with graph.lock:
        version = graph.version
        nodes = graph.nodes()
        edges = graph.edges()
    root = graph.root()
    out_nodes = [{"id": str(n.id), "name": n.name, "type": n.type, "agent_id": n.agent_id,
                  "attrs": {k: _json_value(a.code, a.value) for k, a in sorted(n.attrs.items())}}
                 for n in sorted(nodes, key=lambda n: n.id)]
    out_edges = [{"src": str(e.src), "dst": str(e.dst), "type": e.type,
                  "attrs": {k: _json_value(a.code, a.value) for k, a in sorted(e.attrs.items())}}
                 for e in edges]
    objects, robot = [], None
    if root is not None:
        for n in nodes:
            is_obj = "obj_uid" in n.attrs
            if not is_obj and n.type not in ROBOT_TYPES:
                continue
            try:
                (x, y, z), (_, _, rz) = rt.pose(root.id, n.id)
            except DsrError:
                continue
            if not is_obj:
                robot = {"name": n.name, "x": float(x), "y": float(y), "yaw": float(rz)}
                continue
            err = n.get("obj_pose_err", [0.0] * 6)
            objects.append({
                "id": str(n.id), "name": n.name, "type": n.type, "obj_type": n.get("obj_type", n.type),
                "obj_id": n.get("obj_id", ""), "uid": str(n.get("obj_uid")),
                "c_id": n.get("obj_c_id", 0.0), "c_type": n.get("obj_c_type", 0.0),
                "x": float(x), "y": float(y), "z": float(z), "yaw": float(rz),
                "ex": float(err[0]) if len(err) > 0 else 0.0, "ey": float(err[1]) if len(err) > 1 else 0.0,
                "t": n.get("obj_timestamp", 0.0), "sources": n.get("obj_sources", ""),
            })
    objects.sort(key=lambda o: o["name"])
    return {"graph": graph.name, "version": version, "root": None if root is None else str(root.id),
            "nodes": out_nodes, "edges": out_edges, "objects": objects, "robot": robot}
