"""Replicas converge: in-process under loss, reordering, duplication and a partition that heals; and
across processes over real Zenoh on loopback, with a late participant joining through the queryable."""

from __future__ import annotations

import hashlib
import json
import random
import subprocess
import sys
import textwrap
import threading
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mmr.dsr import dsrjson
from mmr.dsr.graph import DsrError, Graph
from mmr.dsr.ops import NodeOp
from mmr.dsr.replica import Replica
from mmr.dsr.transport import InProcNetwork


def _state(g: Graph) -> str:
    return json.dumps(dsrjson.dump(g), sort_keys=True)


def _random_writes(g: Graph, rng: random.Random, root: int) -> None:
    people = [n.id for n in g.nodes("person")]
    r = rng.random()
    if r < 0.3 or not people:
        nid = g.insert_node("person", None, {"score": rng.random()})
        g.insert_or_assign_rt(root, nid, [rng.uniform(-5e3, 5e3), rng.uniform(-5e3, 5e3), 0], [0, 0, 0])
    elif r < 0.45:
        g.delete_node(rng.choice(people))
    elif r < 0.55:
        a, b = rng.sample(people, 2) if len(people) > 1 else (people[0], root)
        g.insert_or_assign_edge(a, b, "near", {"d": rng.random()})
    else:
        nid = rng.choice(people)
        g.update_node_attrs(nid, {"score": rng.random(), "seen_by": g.agent_id})
        g.insert_or_assign_rt(root, nid, [rng.uniform(-5e3, 5e3), 0, 0], [0, 0, rng.uniform(-3, 3)])


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31), loss=st.floats(0.0, 0.4), duplicate=st.floats(0.0, 0.3))
def test_three_replicas_converge_under_loss_reordering_duplication_and_partition(
        seed: int, loss: float, duplicate: float) -> None:
    rng = random.Random(seed)
    net = InProcNetwork(seed=seed, loss=loss, duplicate=duplicate, reorder=0.5)
    graphs = [Graph(agent, "world") for agent in (3, 1, 2)]
    replicas = [Replica(g, net.endpoint(f"p{i}")) for i, g in enumerate(graphs)]
    reference = Graph(4000, "world")  # sees every op, in order, without loss
    root = graphs[0].insert_node("root", "world")
    reference.apply(list(graphs[0]._outbox))
    replicas[0].flush()
    for r in replicas[1:]:
        r.join()  # a participant asks for the whole graph when it joins
    steps = 120
    for step in range(steps):
        if step == steps // 4:
            net.partition({"p0"}, {"p1", "p2"})
        if step == 3 * steps // 4:
            net.heal()
        g = rng.choice(graphs)
        if root in g:
            _random_writes(g, rng, root)
        for r in replicas:
            reference.apply(list(r.graph._outbox))
            r.flush()
        net.pump(rng.randrange(0, 8))
        if step % 10 == 0:  # anti-entropy rounds also happen during the partition
            for r in replicas:
                r.send_digest()
    net.heal()
    for _ in range(40):  # digest rounds after the heal: with 40 % loss a repair can take several
        net.pump()
        for r in replicas:
            r.tick()
        net.pump()
        if len({tuple(g.digest()) for g in graphs}) == 1:
            break
    net.pump()
    states = {_state(g) for g in graphs}
    assert len(states) == 1, "replicas differ"
    assert states == {_state(reference)}, "replicas converged to something else than every op applied"
    assert len({tuple(g.digest()) for g in graphs}) == 1
    assert all(g.pending == 0 for g in graphs)


def test_repair_needs_two_digests_and_then_restores_lost_changes() -> None:
    net = InProcNetwork(seed=1)
    a, b = Graph(1, "w"), Graph(2, "w")
    ra, rb = Replica(a, net.endpoint("a")), Replica(b, net.endpoint("b"))
    root = a.insert_node("root", "world")
    for i in range(200):
        a.insert_node("chair", f"chair_{i}", {"i": i})
    ra.flush()
    net.in_flight.clear()  # every delta lost
    assert root not in b
    ra.send_digest()
    rb.send_digest()
    net.pump()
    assert root not in b, "one differing digest is not enough (deltas may be in flight)"
    ra.send_digest()
    rb.send_digest()
    net.pump()
    assert len(b) == 201 and b.get_node("chair_7").get("i") == 7
    assert _state(a) == _state(b) and ra.stats.repairs_sent >= 1


def test_tombstones_are_compacted_and_a_delayed_copy_does_not_bring_a_node_back() -> None:
    net = InProcNetwork(seed=2)
    a, b = Graph(1, "w"), Graph(2, "w")
    ra, rb = Replica(a, net.endpoint("a")), Replica(b, net.endpoint("b"))
    root = a.insert_node("root", "world")
    people = [a.insert_node("person", f"p{i}", {"i": i}) for i in range(20)]
    for nid in people:
        a.insert_or_assign_rt(root, nid, [1.0, 2.0, 0.0], [0.0, 0.0, 0.0])
    ra.flush()
    net.pump()
    old_copies = [op for op in a.all_ops() if isinstance(op, NodeOp) and op.id in people]
    old_parts = [op for op in a.all_ops() if not isinstance(op, NodeOp)
                 and (getattr(op, "id", None) in people[:15] or getattr(op, "dst", None) in people[:15])]
    for nid in people[:15]:
        a.delete_node(nid)
    ra.flush()
    net.pump()
    assert a.tombstones == b.tombstones == 15 and _state(a) == _state(b)
    before = a.registers
    horizon = a.clock.now() + 1  # every tombstone so far is older
    assert a.compact_tombstones(horizon) == 15
    assert a.tombstones == 0 and a.registers == before - 15
    # b has not compacted yet: its digest differs, and the repair it sends back is ignored by a
    for _ in range(2):
        ra.send_digest()
        rb.send_digest()
        net.pump()
    assert a.tombstones == 0 and a.stale_ignored >= 15
    assert b.compact_tombstones(horizon) == 15
    assert a.digest() == b.digest() and _state(a) == _state(b)
    # a copy of the creation of a deleted node, delayed until after the compaction, is ignored
    assert not a.apply(old_copies)
    assert [n.name for n in a.nodes("person")] == [f"p{i}" for i in range(15, 20)]
    # and so are late copies of their attributes and RT edges: they once waited in pending for a node
    # that never comes back, and were rejected as orphans when it expired
    assert {type(op).__name__ for op in old_parts} == {"NodeAttrOp", "EdgeOp", "EdgeAttrOp"}
    stale = a.stale_ignored
    assert not a.apply(old_parts)
    assert a.pending == 0 and a.stale_ignored >= stale + len(old_parts)
    # nor is such a node inserted again from a file (it once reported success and wrote nothing)
    assert a.is_dead(people[0])
    with pytest.raises(DsrError, match="already used"):
        a.insert_node("person", "again", node_id=people[0])
    # what is new is still applied
    fresh = b.insert_node("person", "late")
    rb.flush()
    net.pump()
    assert fresh in a


def test_after_a_compaction_an_old_node_never_held_still_arrives() -> None:
    # a participant whose join missed a peer: its first compaction must not shut out the peer's old
    # nodes, only the ones it deleted itself
    a, c = Graph(1, "w"), Graph(3, "w")
    old = a.insert_node("chair", "chair_1", {"i": 1})
    gone = c.insert_node("person", "p")
    c.delete_node(gone)
    assert c.compact_tombstones(a.clock.now() + 1) == 1  # the chair's stamp is older than the horizon
    assert not c.apply(a.all_ops())
    assert old in c and c.get_node("chair_1").get("i") == 1 and c.stale_ignored == 0


def test_the_replicator_compacts_tombstones_older_than_its_horizon() -> None:
    import pytest

    net = InProcNetwork(seed=3)
    g = Graph(1, "w")
    keep, compact = Replica(g, net.endpoint("a")), Replica(Graph(2, "w"), net.endpoint("b"),
                                                            tombstone_horizon=1e-9)
    nid = g.insert_node("person", "gone")
    g.delete_node(nid)
    keep.tick()
    net.pump()
    assert g.tombstones == 1  # horizon 0: kept
    compact.tick()
    assert compact.graph.tombstones == 0 and compact.graph.compacted == 1
    with pytest.raises(ValueError, match="tombstone_horizon"):
        Replica(Graph(3, "w"), net.endpoint("c"), tombstone_horizon=-1.0)


PEER = textwrap.dedent("""
    import hashlib, json, sys, time
    from mmr.dsr.participant import DsrSection, Participant
    from mmr.dsr.transport import zenoh_config
    import zenoh
    agent, port, n = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    session = zenoh.open(zenoh_config([f"tcp/127.0.0.1:0"], [f"tcp/127.0.0.1:{port}"]))
    p = Participant(session, DsrSection(graph="conv", agent_id=agent, digest_period=0.2, join_timeout=3.0))
    g = p.graph
    deadline = time.monotonic() + 10
    while g.root() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    root = g.root().id
    mine = []
    for i in range(n):
        nid = g.insert_node("person", f"p{agent}_{i}", {"i": i})
        g.insert_or_assign_rt(root, nid, [i * 10.0, agent, 0], [0, 0, 0])
        mine.append(nid)
        if i % 7 == 0:
            g.update_node_attrs(root, {"last_writer": agent})  # concurrent writes of one attribute
    for nid in mine[::3]:
        g.delete_node(nid)
    for nid in mine[1::3]:
        g.update_node_attrs(nid, {"i": -1})
    print("written", flush=True)
    end = time.monotonic() + 15
    while time.monotonic() < end:
        h = hashlib.sha1(repr(g.digest()).encode()).hexdigest()
        print("digest", h, len(g), flush=True)
        if sys.stdin.closed:
            break
        time.sleep(0.1)
    p.close(); session.close()
""")


def _reader(proc: subprocess.Popen, last: dict[str, str]) -> None:
    for line in proc.stdout:  # type: ignore[union-attr]
        last[str(proc.pid)] = line.strip()


def test_three_processes_converge_over_zenoh() -> None:
    import zenoh

    from mmr.dsr.participant import DsrSection, Participant
    from mmr.dsr.transport import zenoh_config

    port, n = 17501, 60
    session = zenoh.open(zenoh_config([f"tcp/127.0.0.1:{port}"], []))
    me = Participant(session, DsrSection(graph="conv", agent_id=10, digest_period=0.2, join_timeout=0.0))
    g = me.graph
    root = g.insert_node("root", "world")
    procs, last = [], {}
    try:
        for agent in (11, 12):
            proc = subprocess.Popen([sys.executable, "-c", PEER, str(agent), str(port), str(n)],
                                    stdout=subprocess.PIPE, text=True)
            procs.append(proc)
            threading.Thread(target=_reader, args=(proc, last), daemon=True).start()
            if agent == 11:
                time.sleep(1.0)  # the second joins a graph that already has the first's nodes
        for i in range(n):
            nid = g.insert_node("chair", f"c{i}")
            g.insert_or_assign_rt(root, nid, [0, i * 10.0, 0], [0, 0, 0])
            if i % 7 == 0:
                g.update_node_attrs(root, {"last_writer": 10})
        expected = 1 + n + 2 * (n - len(range(0, n, 3)))
        deadline = time.monotonic() + 30
        ok = False
        while time.monotonic() < deadline:
            mine = hashlib.sha1(repr(g.digest()).encode()).hexdigest()
            theirs = [last.get(str(p.pid), "") for p in procs]
            if len(g) == expected and all(t == f"digest {mine} {expected}" for t in theirs):
                ok = True
                break
            time.sleep(0.1)
        assert ok, f"no convergence: here {len(g)} nodes (expected {expected}), peers {theirs}"
        assert g.get_node("p11_1").get("i") == -1 and "p12_0" not in g and g.get_node("p12_2").get("i") == 2
        assert g.get_node("world").get("last_writer") in (10, 11, 12)
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(10)
        me.close()
        session.close()


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31))
def test_any_order_and_duplication_of_ops_gives_the_same_replica(seed: int) -> None:
    """The registers' merge is commutative and idempotent: ops from two writers (edges deleted and
    inserted again, attributes removed, nodes deleted), shuffled and duplicated, give one state."""
    rng = random.Random(seed)
    a, b = Graph(1, "w"), Graph(2, "w")
    root = a.insert_node("root", "world")
    b.apply(a.take_outbox())
    log = list(b.all_ops())
    for _ in range(60):
        g, other = (a, b) if rng.random() < 0.5 else (b, a)
        people = [n.id for n in g.nodes("person")]
        r = rng.random()
        if r < 0.25 or not people:
            nid = g.insert_node("person", None, {"s": rng.random()})
            g.insert_or_assign_rt(root, nid, [rng.random(), 0, 0], [0, 0, 0])
        elif r < 0.35:
            g.delete_node(rng.choice(people))
        elif r < 0.5:
            x = rng.choice(people)
            if g.get_edge(x, root, "near") is None:
                g.insert_or_assign_edge(x, root, "near", {"d": rng.random()})
            else:
                g.delete_edge(x, root, "near")
        elif r < 0.6:
            x = rng.choice(people)
            if "s" in g.get_node(x).attrs:
                g.remove_node_attr(x, "s")
        else:
            g.update_node_attrs(rng.choice(people), {"s": rng.random()})
        ops = g.take_outbox()
        log += ops
        if rng.random() < 0.7:  # the other writer sees it now, or only later
            other.apply(ops)
    in_order = Graph(10, "w")
    in_order.apply(log)
    shuffled = log + rng.sample(log, len(log) // 3)
    rng.shuffle(shuffled)
    mixed = Graph(11, "w")
    for i in range(0, len(shuffled), 7):
        mixed.apply(shuffled[i:i + 7])
    assert _state(mixed) == _state(in_order)
    assert mixed.digest() == in_order.digest() and mixed.pending == in_order.pending == 0
