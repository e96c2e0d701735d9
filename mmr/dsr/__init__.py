"""The DSR working-memory graph: a replicated, persisted graph of nodes, edges and typed attributes.

    graph = Graph(agent_id=12, name="world")
    root = graph.insert_node("root", "world")
    chair = graph.insert_node("chair", "chair_3", {"obj_c_type": 0.8})
    graph.insert_or_assign_rt(root, chair, [1200.0, 300.0, 0.0], [0.0, 0.0, 1.57])
    RTTree(graph).transform(root, chair)           # 4x4, mm

Modules: `types` (attribute type codes 0-13), `ids` (node ids, stamps), `ops` (the wire deltas),
`graph` (the replica and its signals), `rt` (transforms), `store` (SQLite WAL), `dsrjson` (DSR's JSON
files), `replica` (deltas, anti-entropy, join), `transport` (in-process and Zenoh), `participant`
(a replica on Zenoh from config, as agents and `mmr inspect` use it).
"""

from mmr.dsr.graph import Attr, DsrError, Edge, Graph, Node, Rejection, Signal, Typed
from mmr.dsr.rt import RTTree, rt_matrix
from mmr.dsr.types import AttrType, AttrTypeError

__all__ = ["Attr", "AttrType", "AttrTypeError", "DsrError", "Edge", "Graph", "Node", "RTTree", "Rejection",
           "Signal", "Typed", "rt_matrix"]
