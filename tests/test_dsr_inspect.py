"""`mmr inspect` against a DSR JSON file and against a running graph joined over Zenoh."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mmr.cli import main
from mmr.dsr import dsrjson
from mmr.dsr.graph import Graph, Typed

ROOT = Path(__file__).resolve().parents[1]


def _file(tmp_path: Path) -> Path:
    g = Graph(1, "world")
    root = g.insert_node("root", "world")
    robot = g.insert_node("omnirobot", "robot")
    g.insert_or_assign_rt(root, robot, [1000, 0, 0], [0, 0, 0])
    chair = g.insert_node("chair", "chair_2", {"obj_uid": Typed(7, 2), "obj_c_type": 0.75})
    g.insert_or_assign_rt(robot, chair, [0, 2000, 0], [0, 0, 0])
    path = tmp_path / "g.json"
    dsrjson.write(g, path)
    return path


def test_inspect_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _file(tmp_path)
    assert main(["inspect", "--file", str(path), "tree"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "world (root)"
    assert out[1].startswith("  robot (omnirobot)  x=1.000 y=0.000")
    assert out[2].startswith("    chair_2 (chair)  x=1.000 y=2.000")
    assert main(["inspect", "nodes", "--file", str(path), "--json", "--type", "chair"]) == 0  # after, too
    rows = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in rows] == ["chair_2"]
    assert main(["inspect", "--file", str(path), "node", "chair_2"]) == 0
    out = capsys.readouterr().out
    assert "obj_c_type" in out and "(2) 0.75" in out and "<- RT robot" in out
    assert "agent=1" in out  # who made it, as the file says (the reading tool is not its creator)
    assert main(["inspect", "--file", str(path), "node", "nothing"]) == 1
    assert f"no node 'nothing' in {path}" in capsys.readouterr().err  # not in a graph 'dsr'
    # export then import into another file
    out_path = tmp_path / "copy.json"
    assert main(["inspect", "--file", str(path), "export", str(out_path)]) == 0
    other = tmp_path / "other.json"
    g = Graph(2, "world")
    g.insert_node("person", "alice")
    dsrjson.write(g, other)
    assert main(["inspect", "--file", str(other), "import", str(out_path)]) == 0
    merged = dsrjson.read(other)
    assert {n.name for n in merged.nodes()} == {"alice", "world", "robot", "chair_2"}
    bad = json.loads(path.read_text())
    next(iter(bad["DSRModel"]["symbols"].values()))["agent_id"] = "me"
    path.write_text(json.dumps(bad))
    with pytest.raises(dsrjson.DsrJsonError, match="agent_id: 'me' is not an agent id"):
        dsrjson.read(path)


def test_inspect_a_graph_stores_sqlite_file_as_it_is(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    import sqlite3

    from mmr.dsr.store import Store

    db = tmp_path / "dsr_world.sqlite"  # what a deployment's graph agent leaves behind
    store = Store(db)
    g = Graph(100, "world")
    store.attach(g)
    root = g.insert_node("root", "world")
    person = g.insert_node("person", "person_1", {"obj_c_type": 0.9})
    g.insert_or_assign_rt(root, person, [1000, 500, 0], [0, 0, 0])
    store.commit()
    assert main(["inspect", "--file", str(db), "nodes", "--json"]) == 0  # while its agent still runs
    assert "person_1" in capsys.readouterr().out
    store.close()
    before, files = db.read_bytes(), sorted(tmp_path.iterdir())
    assert main(["inspect", "--file", str(db), "node", "person_1"]) == 0
    out = capsys.readouterr().out
    assert "person_1  type=person" in out and "agent=100" in out and "0.9" in out
    assert db.read_bytes() == before and sorted(tmp_path.iterdir()) == files  # read only: no -wal, -shm
    assert main(["inspect", "--file", str(db), "import", str(_file(tmp_path))]) == 2
    assert "graph-store agent's store" in capsys.readouterr().err
    other = tmp_path / "other.sqlite"
    with sqlite3.connect(other) as con:
        con.execute("CREATE TABLE accounts (id INTEGER)")
    assert main(["inspect", "--file", str(other), "nodes"]) == 2
    assert "another application's database" in capsys.readouterr().err


def test_inspect_bad_file_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"DSRModel": {"symbols": {"1": {"id": 1, "type": "root", "name": "w", '
                   '"attribute": {"level": {"type": 1, "value": 1.5}}}}}}')
    assert main(["inspect", "--file", str(bad), "nodes"]) == 2
    assert "symbols/1/attribute/level" in capsys.readouterr().err


def test_inspect_a_running_graph(tmp_path: Path) -> None:
    import zenoh

    from mmr.dsr.participant import DsrSection, Participant
    from mmr.dsr.transport import zenoh_config

    port = 17540
    session = zenoh.open(zenoh_config([f"tcp/127.0.0.1:{port}"], []))
    holder = Participant(session, DsrSection(graph="world", agent_id=1, join_timeout=0.0))
    g = holder.graph
    root = g.insert_node("root", "world")
    p = g.insert_node("person", "person_1", {"obj_c_type": 0.5})
    g.insert_or_assign_rt(root, p, [500, 250, 0], [0, 0, 0])
    holder.replica.flush()
    cmd = [sys.executable, "-m", "mmr", "inspect", "--connect", f"tcp/127.0.0.1:{port}", "--agent-id", "3000"]
    try:
        r = subprocess.run([*cmd, "--json", "node", "person_1"], cwd=ROOT, capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 0, r.stderr
        node = json.loads(r.stdout)
        assert node["attributes"]["obj_c_type"]["value"] == 0.5 and node["attributes"]["level"]["value"] == 1
        export = tmp_path / "live.json"
        r = subprocess.run([*cmd, "export", str(export)], cwd=ROOT, capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 0, r.stderr
        assert dsrjson.read(export).get_node("person_1").get("obj_c_type") == 0.5
        # import writes into the running graph: the holder receives it
        extra = Graph(9, "world")
        extra.insert_node("chair", "chair_9", {"c": 1})
        src = tmp_path / "extra.json"
        dsrjson.write(extra, src)
        r = subprocess.run([*cmd, "import", str(src)], cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        assert "confirmed by agent 1" in r.stdout  # read back from the holder
        deadline = time.monotonic() + 5
        while g.find_node("chair_9") is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert g.find_node("chair_9") is not None and g.get_node("chair_9").get("c") == 1
        # watch prints changes as they happen
        proc = subprocess.Popen([*cmd, "watch", "--duration", "4"], cwd=ROOT, stdout=subprocess.PIPE,
                                text=True)
        first = proc.stdout.readline()  # type: ignore[union-attr]
        assert "watching graph 'world'" in first
        g.update_node_attrs(p, {"obj_c_type": 0.9})
        out, _ = proc.communicate(timeout=30)
        assert "node person_1: obj_c_type" in out
    finally:
        holder.close()
        session.close()


def test_inspect_serve_a_file(tmp_path: Path) -> None:
    import urllib.request

    path = _file(tmp_path)
    proc = subprocess.Popen([sys.executable, "-m", "mmr", "inspect", "--file", str(path), "serve",
                             "--http-port", "0", "--duration", "20"], cwd=ROOT, stdout=subprocess.PIPE,
                            text=True)
    try:
        line = proc.stdout.readline()  # type: ignore[union-attr]
        assert line.startswith("viewer on http://127.0.0.1:"), line
        url = line.split()[2]
        with urllib.request.urlopen(url + "api/graph", timeout=5) as r:
            view = json.loads(r.read())
        assert [o["name"] for o in view["objects"]] == ["chair_2"]
        assert view["objects"][0]["x"] == 1.0 and view["objects"][0]["y"] == 2.0
        with urllib.request.urlopen(url, timeout=5) as r:
            assert b"viewer.js" in r.read()
    finally:
        proc.terminate()
        proc.wait(10)


def test_inspect_without_a_running_graph_says_so(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", "--port", "17545", "--join-timeout", "0.3", "nodes"]) == 1
    assert "no participant of graph 'world' (port 17545) answered" in capsys.readouterr().err
