"""SQLite persistence of a replica: what is committed comes back on restore, deletions included;
marks travel in the same transaction; a replica counts undecodable replication messages."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from mmr.dsr import dsrjson
from mmr.dsr.graph import Graph
from mmr.dsr.ops import DeltaBatch, encode
from mmr.dsr.replica import Replica
from mmr.dsr.store import Store
from mmr.dsr.transport import InProcNetwork


def test_restore_gives_back_the_committed_replica(tmp_path: Path) -> None:
    db = tmp_path / "g.sqlite"
    store = Store(db)
    g = Graph(7, "w")
    store.attach(g)
    root = g.insert_node("root", "world")
    keep = g.insert_node("person", "keep", {"c": 0.5})
    gone = g.insert_node("chair", "gone", {"c": 0.1, "d": [1.0, 2.0]})
    g.insert_or_assign_rt(root, keep, [100, 0, 0], [0, 0, 0])
    g.insert_or_assign_rt(root, gone, [0, 100, 0], [0, 0, 0])
    assert store.commit({"iteration": 3}) > 0
    g.delete_node(gone)
    g.update_node_attrs(keep, {"c": 0.75})
    g.insert_node("table", "uncommitted")
    store.commit()
    g.update_node_attrs(keep, {"c": 0.9})  # observed, never committed: may be lost, and is
    store.close()
    with sqlite3.connect(db) as con:
        assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        keys = [r[0] for r in con.execute("SELECT key FROM regs")]
    assert not any(str(gone) in k and k.startswith("('na'") for k in keys), "attributes of a deleted node"
    store2 = Store(db)
    h = Graph(7, "w")
    n = store2.restore(h)
    assert n == len(keys) and store2.marks() == {"iteration": 3}
    assert h.get_node("keep").get("c") == 0.75 and "gone" not in h and h.is_dead(gone)
    assert "uncommitted" in h and h.get_edge(root, keep, "RT") is not None
    # the restored replica mints ids after its old ones, and its digest matches a replica of the same ops
    assert h.insert_node("person", "new") > max(n_.id for n_ in h.nodes() if n_.name != "new")
    h.delete_node("new")
    ref = Graph(8, "w")
    ref.apply(h.all_ops())
    assert dsrjson.dump(ref) == dsrjson.dump(h) and ref.digest() == h.digest()


def test_replica_counts_bad_messages() -> None:
    net = InProcNetwork()
    r = Replica(Graph(1, "w"), net.endpoint("a"))
    r.handle("delta", b"\x00\x01garbage")
    r.handle("delta", encode(DeltaBatch(v=2, graph="w", sender=2, ops=[])))
    assert r.stats.decode_errors == 2 and "unknown schema version 2" in r.stats.last_rejection
    r.handle("delta", encode(DeltaBatch(graph="other", sender=2, ops=[])))  # another graph: ignored
    assert r.stats.batches_received == 0


def test_two_participants_with_one_agent_id_are_told_apart() -> None:
    net = InProcNetwork()
    a = Replica(Graph(5, "w"), net.endpoint("a"))
    b = Replica(Graph(5, "w"), net.endpoint("b"))  # a copied config
    c = Replica(Graph(6, "w"), net.endpoint("c"))
    for r in (a, b, c):
        r.send_digest()
    net.pump()
    assert a.stats.agent_id_clashes == 1 and b.stats.agent_id_clashes == 1 and c.stats.agent_id_clashes == 0


def test_a_corrupt_store_is_a_clear_error(tmp_path: Path) -> None:
    import pytest

    from mmr.dsr.store import StoreError

    bad = tmp_path / "bad.sqlite"
    bad.write_bytes(b"this is not a database" * 100)
    with pytest.raises(StoreError, match=r"bad\.sqlite"):
        Store(bad).restore(Graph(1, "w"))
    # another application's database is left untouched (a typo in [dsr] store once took it over)
    import sqlite3

    other = tmp_path / "other.sqlite"
    with sqlite3.connect(other) as db:
        db.execute("CREATE TABLE customers (name TEXT)")
    before = other.read_bytes()
    with pytest.raises(StoreError, match="another application's database"):
        Store(other)
    assert other.read_bytes() == before
    # a row that is no BLOB is the store's error, not a TypeError
    ours = tmp_path / "ours.sqlite"
    Store(ours)
    with sqlite3.connect(ours) as db:
        db.execute("INSERT INTO regs VALUES ('k', 'text, not an op')")
    with pytest.raises(StoreError, match="cannot restore"):
        Store(ours).restore(Graph(1, "w"))


def test_compacted_tombstones_leave_the_store(tmp_path: Path) -> None:
    g = Graph(1, "w")
    store = Store(tmp_path / "g.sqlite")
    store.attach(g)
    g.insert_node("root", "world")
    gone = [g.insert_node("person", f"p{i}") for i in range(3)]
    for nid in gone:
        g.delete_node(nid)
    store.commit()
    rows = sqlite3.connect(tmp_path / "g.sqlite").execute("SELECT COUNT(*) FROM regs").fetchone()[0]
    assert g.compact_tombstones(g.clock.now() + 1) == 3
    store.commit()
    after = sqlite3.connect(tmp_path / "g.sqlite").execute("SELECT COUNT(*) FROM regs").fetchone()[0]
    assert after == rows - 3
    restored = Graph(1, "w")
    Store(tmp_path / "g.sqlite").restore(restored)
    assert restored.tombstones == 0 and [n.name for n in restored.nodes()] == ["world"]
