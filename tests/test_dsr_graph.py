"""The DSR graph replica on its own: typed attributes, bad deltas, buffering, names, RT, JSON, signals."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mmr.dsr import dsrjson
from mmr.dsr.graph import DsrError, Graph, Typed
from mmr.dsr.ids import IdGenerator, split_id
from mmr.dsr.ops import DeltaBatch, DeltaError, EdgeOp, NodeAttrOp, NodeOp, decode, encode
from mmr.dsr.rt import RTTree, rt_matrix
from mmr.dsr.types import AttrType, AttrTypeError, check_value, coerce_json_value


def test_type_codes_check_values() -> None:
    assert check_value(AttrType.INT, 5) == 5
    assert check_value(AttrType.FLOAT_VECTOR, [1, 2.5]) == [1.0, 2.5]
    assert check_value(AttrType.BYTE_VECTOR, [1, 255]) == b"\x01\xff"
    assert check_value(AttrType.UINT64, 2**64 - 1) == 2**64 - 1
    assert check_value(AttrType.VEC3, [0, 0, 1]) == [0.0, 0.0, 1.0]
    for code, bad in [(AttrType.INT, 2**31), (AttrType.INT, True), (AttrType.STRING, 3), (AttrType.BOOL, 1),
                      (AttrType.FLOAT, float("nan")), (AttrType.DOUBLE, math.inf), (AttrType.UINT, -1),
                      (AttrType.UINT64_VECTOR, [1, -2]), (AttrType.VEC3, [1.0, 2.0]),
                      (AttrType.BYTE_VECTOR, [256])]:
        with pytest.raises(AttrTypeError):
            check_value(code, bad)
    with pytest.raises(AttrTypeError, match="unknown attribute type code 14"):
        check_value(14, 1)
    assert coerce_json_value(7, "18446744073709551615") == 2**64 - 1


def test_ids_have_dsr_layout_and_are_unique() -> None:
    gen = IdGenerator(42)
    ids = [gen.new_id() for _ in range(10_000)]  # more than 4096 per 10 ms tick: borrows ticks
    assert len(set(ids)) == len(ids) and ids == sorted(ids)
    assert all(split_id(i)[2] == 42 for i in ids)
    with pytest.raises(ValueError, match="4095"):
        IdGenerator(4096)


def _two() -> tuple[Graph, Graph, int]:
    a, b = Graph(1, "g"), Graph(2, "g")
    root = a.insert_node("root", "world")
    b.apply(a.take_outbox())
    return a, b, root


def test_bad_deltas_are_rejected_with_a_reason() -> None:
    a, b, root = _two()
    t = a.clock.now()
    rejected = b.apply([
        NodeAttrOp(root, "x", t, 1, 99, 1.0),  # unknown attribute type
        NodeAttrOp(root, "level", t, 1, AttrType.STRING, "zero"),  # wrong type for a DSR-typed name
        NodeAttrOp(root, "n", t, 1, AttrType.INT, "five"),  # value of the wrong type
        NodeOp(123, t, 1, True, "x", "", 1),  # node without a type
    ])
    reasons = [r.reason for r in rejected]
    assert len(reasons) == 4
    assert "unknown attribute type code 99" in reasons[0]
    assert "'level'" in reasons[1] and "DSR types it 1" in reasons[1]
    assert "'five' is not an integer" in reasons[2]
    assert "has no type" in reasons[3]
    assert b.rejected["bad attribute"] == 3
    assert "n" not in b.get_node(root).attrs
    # an edge to a node never seen waits, then is rejected with a reason
    assert b.apply([EdgeOp(root, 777, "RT", t, 1, True)], now=0.0) == []
    assert b.pending == 1 and b.edges(root) == []
    (r,) = b.expire_pending(5.0, now=10.0)
    assert r.reason.startswith("edge to missing node") and "777" in r.reason
    assert b.pending == 0
    # local writes are checked at once
    with pytest.raises(DsrError, match="no such node"):
        a.insert_or_assign_edge(root, 777, "RT")
    with pytest.raises(DsrError, match=r"'parent'.*is not an integer"):
        a.update_node_attrs(root, {"parent": "root"})


def test_wire_legal_extremes_cannot_stop_this_agent_publishing() -> None:
    # a remote stamp of 2**64 - 1 once set the clock so that the next local stamp no longer encoded
    g = Graph(1)
    (r,) = g.apply([NodeOp(5, 2**64 - 1, 2, True, "", "person", 2)], now=0.0)
    assert r.reason.startswith("bad stamp")
    (r,) = g.apply([NodeOp(-1, 5, 2, True, "", "person", 2)], now=0.0)
    assert "not a uint64" in r.reason
    # ... and so an attribute stamp on a known node (the fast path for fresh attributes)
    known = g.insert_node("person")
    (r,) = g.apply([NodeAttrOp(known, "n", 2**64 - 1, 2, AttrType.INT, 5)], now=0.0)
    assert r.reason.startswith("bad stamp")
    # a remote node id shaped like ours at the last tick once made the next id overflow 64 bits
    last = ((2**40 - 1) << 24) | (0xFFF << 12) | 1
    assert g.apply([NodeOp(last, 5, 2, True, "", "person", 2)], now=0.0) == []
    mine = g.insert_node("person")
    assert mine < 2**64 and split_id(mine)[2] == 1
    assert decode(encode(DeltaBatch(graph="dsr", sender=1, ops=g.take_outbox()))).ops


def test_a_bad_attribute_older_than_its_register_is_still_rejected() -> None:
    a, b, root = _two()
    a.update_node_attrs(root, {"x": 1.0})
    b.apply(a.take_outbox())
    t = a.clock.now()
    # older than the register b holds, and newer: both rejected, with the same reason
    rejected = b.apply([NodeAttrOp(root, "x", 1, 1, 2, "bad"),  # a plain int code: the fast path
                        NodeAttrOp(root, "x", t + 5, 1, 2, "bad")])
    assert len(rejected) == 2
    for r in rejected:
        assert r.reason == f"bad attribute: node {root}: attribute 'x': float (type 2): 'bad' is not a number"
    assert b.rejected["bad attribute"] == 2
    assert b.get_node(root).attrs["x"].value == 1.0


def test_deltas_before_their_node_are_buffered() -> None:
    a, b, root = _two()
    chair = a.insert_node("chair", "chair_1", {"c": 0.5})
    a.insert_or_assign_rt(root, chair, [1000, 0, 0], [0, 0, 0])
    ops = a.take_outbox()
    node_op = [o for o in ops if isinstance(o, NodeOp)]
    rest = [o for o in ops if not isinstance(o, NodeOp)]
    assert b.apply(rest) == []
    assert "chair_1" not in b and b.pending > 0
    b.apply(node_op)
    assert b.pending == 0
    assert b.get_node("chair_1").get("c") == 0.5 and b.get_node("chair_1").get("level") == 1
    assert b.get_edge(root, chair, "RT").get("rt_translation") == [1000.0, 0.0, 0.0]


def test_lww_tie_break_tombstones_and_names() -> None:
    a, b, root = _two()
    t = a.clock.now()
    # same time, different agents: the higher agent id wins, in any order
    ops = [NodeAttrOp(root, "v", t, 1, 1, 10), NodeAttrOp(root, "v", t, 2, 1, 20)]
    a.apply(ops)
    b.apply(ops[::-1])
    assert a.get_node(root).get("v") == b.get_node(root).get("v") == 20
    # two agents name two nodes alike: the lower id keeps the name everywhere
    na = a.insert_node("person", "bob")
    nb = b.insert_node("person", "bob")
    oa, ob = a.take_outbox(), b.take_outbox()
    a.apply(ob)
    b.apply(oa)
    low, high = sorted((na, nb))
    for g in (a, b):
        assert g.id_of("bob") == low
        assert g.get_node(high).name == f"person_{high:x}"
    # a deleted node stays deleted: a later update for it is ignored
    a.delete_node(low)
    b.apply(a.take_outbox())
    late = NodeAttrOp(low, "v", a.clock.now() + 10**9, 2, 1, 5)
    b.apply([late])
    assert low not in b and b.is_dead(low)
    with pytest.raises(DsrError, match="already used"):
        b.insert_node("person", "x", node_id=low)


def test_rt_transforms_match_hand_computed_poses() -> None:
    g = Graph(3)
    root = g.insert_node("root", "world")
    robot = g.insert_node("omnirobot", "robot")
    cam = g.insert_node("rgbd", "camera")
    g.insert_or_assign_rt(root, robot, [2000, 1000, 0], [0, 0, math.pi / 2])  # at (2, 1), facing +y
    g.insert_or_assign_rt(robot, cam, [500, 0, 1200], [0, 0, 0])  # 0.5 m ahead, 1.2 m up
    rt = RTTree(g)
    # the camera: 0.5 m ahead of a robot facing +y is at (2, 1.5, 1.2) in the world
    pos, rot = rt.pose(root, cam)
    np.testing.assert_allclose(pos, [2.0, 1.5, 1.2], atol=1e-9)
    np.testing.assert_allclose(rot, [0, 0, math.pi / 2], atol=1e-9)
    # the world origin seen from the camera: rotate (-2, -1.5, -1.2) by -90 degrees about z
    p = rt.transform_point(cam, root, [0, 0, 0])
    np.testing.assert_allclose(p, [-1500.0, 2000.0, -1200.0], atol=1e-6)
    assert g.get_node(cam).get("level") == 2 and g.get_node(cam).get("parent") == robot
    # T * Rx * Ry * Rz: a point on x rotated by rz then ry
    m = rt_matrix([0, 0, 0], [0, math.pi / 2, math.pi / 2])
    np.testing.assert_allclose(m[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(m[:3, :3] @ [0, 0, 1], [1, 0, 0], atol=1e-12)
    # cached, and invalidated when the robot moves
    rt.transform(root, cam)
    assert rt.hits >= 1
    g.insert_or_assign_rt(root, robot, [0, 0, 0], [0, 0, 0])
    np.testing.assert_allclose(rt.pose(root, cam)[0], [0.5, 0.0, 1.2], atol=1e-9)
    # re-parenting moves the one RT parent
    g.insert_or_assign_rt(root, cam, [0, 0, 0], [0, 0, 0])
    assert g.get_edge(robot, cam, "RT") is None and g.get_node(cam).get("level") == 1


REAL_STYLE = {"DSRModel": {"symbols": {
    "100": {"id": "100", "name": "world", "type": "world",
            "attribute": {"level": {"type": 1, "value": 0}, "color": {"type": 0, "value": "SeaGreen"}},
            "links": [{"src": "100", "dst": 101, "label": "RT", "linkAttribute": {
                "rt_translation": {"type": 3, "value": [1000, -500, 0]},
                "rt_rotation_euler_xyz": {"type": 3, "value": [0, 0, 1.5707963]}}}]},
    "101": {"id": 101, "name": "robot", "type": "omnirobot",
            "attribute": {"parent": {"type": 7, "value": "100"}, "level": {"type": 1, "value": 1},
                          "big": {"type": 7, "value": 18446744073709551615},
                          "ids": {"type": 9, "value": ["1", 2]}, "raw": {"type": 5, "value": [0, 7, 255]},
                          "on": {"type": 4, "value": True}, "w": {"type": 8, "value": 2}},
            "links": []}}}}


def test_json_import_accepts_real_file_forms_and_round_trips(tmp_path) -> None:
    path = tmp_path / "real.json"
    path.write_text(json.dumps(REAL_STYLE))
    g = dsrjson.read(path)
    root = g.root()
    assert root is not None and root.type == "root" and root.name == "world" and root.id == 100
    robot = g.get_node("robot")
    assert robot.get("parent") == 100 and robot.get("big") == 2**64 - 1 and robot.get("ids") == [1, 2]
    assert robot.get("raw") == b"\x00\x07\xff" and robot.attrs["w"].code == 8 and robot.get("w") == 2.0
    np.testing.assert_allclose(RTTree(g).pose(100, 101)[0], [1.0, -0.5, 0.0])
    out = tmp_path / "out.json"
    dsrjson.write(g, out)
    g2 = dsrjson.read(out)
    assert dsrjson.dump(g2) == dsrjson.dump(g)
    assert json.loads(out.read_text())["DSRModel"]["symbols"]["101"]["attribute"]["big"] == \
        {"type": 7, "value": 2**64 - 1}


def test_json_errors_name_the_place(tmp_path) -> None:
    bad = json.loads(json.dumps(REAL_STYLE))
    bad["DSRModel"]["symbols"]["101"]["attribute"]["level"] = {"type": 1, "value": "one"}
    with pytest.raises(dsrjson.DsrJsonError, match="symbols/101/attribute/level"):
        dsrjson.parse(bad)
    bad = json.loads(json.dumps(REAL_STYLE))
    bad["DSRModel"]["symbols"]["100"]["links"][0]["dst"] = 555
    with pytest.raises(dsrjson.DsrJsonError, match="links/0/dst: edge to missing node 555"):
        dsrjson.parse(bad)
    with pytest.raises(dsrjson.DsrJsonError, match="not a DSR file"):
        dsrjson.parse({"nodes": []})
    # RT edges that are no tree: a cycle back to the world, or a second parent (inspect's tree recursed)
    zero = {"type": 3, "value": [0, 0, 0]}
    rt = {"rt_translation": zero, "rt_rotation_euler_xyz": zero}
    cycle = json.loads(json.dumps(REAL_STYLE))
    back = {"src": 101, "dst": 100, "label": "RT", "linkAttribute": rt}
    cycle["DSRModel"]["symbols"]["101"]["links"] = [back]
    with pytest.raises(dsrjson.DsrJsonError, match="cycle through node"):
        dsrjson.load_into(Graph(1), cycle)
    two = json.loads(json.dumps(REAL_STYLE))
    second = {"src": 102, "dst": 101, "label": "RT", "linkAttribute": rt}
    two["DSRModel"]["symbols"]["102"] = {"id": 102, "name": "x", "type": "object", "attribute": {},
                                         "links": [second]}
    with pytest.raises(dsrjson.DsrJsonError, match="two RT parents"):
        dsrjson.load_into(Graph(1), two)
    # two nodes of one name, and a symbol whose id is not its key: once errors without a place, or about
    # an edge "to a missing node"
    twice = json.loads(json.dumps(REAL_STYLE))
    twice["DSRModel"]["symbols"]["101"]["name"] = twice["DSRModel"]["symbols"]["100"]["name"]
    with pytest.raises(dsrjson.DsrJsonError, match=r"symbols/101/name: .* also the name of symbols/100"):
        dsrjson.parse(twice)
    moved = json.loads(json.dumps(REAL_STYLE))
    moved["DSRModel"]["symbols"]["101"]["id"] = 105
    with pytest.raises(dsrjson.DsrJsonError, match="symbols/101/id: id 105 differs from the symbol's key"):
        dsrjson.parse(moved)
    taken = Graph(1)
    taken.insert_node("object", REAL_STYLE["DSRModel"]["symbols"]["101"]["name"])
    with pytest.raises(dsrjson.DsrJsonError, match=r"g\.json: symbols/101: node name .* already taken"):
        dsrjson.load_into(taken, REAL_STYLE, "g.json")
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000)
    with pytest.raises(dsrjson.DsrJsonError, match=r"deep\.json"):
        dsrjson.read(deep)


def test_signals_fire_for_local_and_remote_changes() -> None:
    a, b, root = _two()
    seen: list[tuple] = []
    b.node_updated.connect(lambda nid, t: seen.append(("node", nid, t)))
    b.node_attrs_updated.connect(lambda nid, names: seen.append(("attrs", nid, tuple(names))))
    b.edge_updated.connect(lambda s, d, t: seen.append(("edge", s, d, t)))
    b.node_deleted.connect(lambda nid, t: seen.append(("deleted", nid, t)))
    b.edge_deleted.connect(lambda s, d, t: seen.append(("edge deleted", s, d, t)))
    p = a.insert_node("person", "p")
    a.insert_or_assign_rt(root, p, [0, 0, 0], [0, 0, 0])
    b.apply(a.take_outbox())
    a.delete_node(p)
    b.apply(a.take_outbox())
    kinds = [s[0] for s in seen]
    assert ("node", p, "person") in seen and ("edge", root, p, "RT") in seen
    assert ("deleted", p, "person") in seen and ("edge deleted", root, p, "RT") in seen
    assert kinds.index("deleted") > kinds.index("edge")
    # attribute removals have their own signals
    gone: list[tuple] = []
    b.node_attr_deleted.connect(lambda nid, name: gone.append(("node", nid, name)))
    b.edge_attr_deleted.connect(lambda s, d, t, name: gone.append(("edge", s, d, t, name)))
    q = a.insert_node("person", "q", {"x": 1})
    a.insert_or_assign_edge(root, q, "sees", {"w": 0.5})
    a.remove_node_attr(q, "x")
    a.remove_edge_attr(root, q, "sees", "w")
    b.apply(a.take_outbox())
    assert gone == [("node", q, "x"), ("edge", root, q, "sees", "w")]
    assert "x" not in b.get_node(q).attrs and b.get_edge(root, q, "sees").attrs == {}
    with pytest.raises(DsrError, match="no attribute 'x'"):
        a.remove_node_attr(q, "x")
    # a failing listener is counted, and does not stop the others
    b.node_updated.connect(lambda *_: 1 / 0)
    a.insert_node("chair", "c")
    b.apply(a.take_outbox())
    assert b.node_updated.errors == 1 and seen[-1][0] == "node"


def test_wire_format_rejects_unknown_versions_and_garbage() -> None:
    batch = DeltaBatch(graph="g", sender=1, ops=[NodeOp(1, 2, 1, True, "n", "t", 1)])
    assert decode(encode(batch)) == batch
    with pytest.raises(DeltaError, match="unknown schema version 9"):
        decode(encode(DeltaBatch(v=9, graph="g", sender=1, ops=[])))
    with pytest.raises(DeltaError):
        decode(encode(batch)[:-3])
    g = Graph(1)
    with pytest.raises(DsrError):
        g.insert_node("person", attrs={"obj": Typed(42, 1)})
