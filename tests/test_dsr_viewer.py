"""The web viewer in a real headless browser (Debian chromium via Playwright): it shows the objects of a
running graph (joined over Zenoh, as `mmr inspect serve` does) and updates when one moves. Read-only."""

from __future__ import annotations

import shutil
import time
import urllib.error
import urllib.request

import pytest

from mmr.dsr.graph import Typed
from mmr.dsr.participant import DsrSection, Participant
from mmr.dsr.transport import zenoh_config
from mmr.dsr.types import AttrType
from mmr.dsr.viewer import ViewerServer

CHROMIUM = "/usr/bin/chromium"


def _obj_attrs(uid: int, kind: str, c: float) -> dict[str, object]:
    return {"obj_uid": Typed(AttrType.UINT64, uid), "obj_type": kind, "obj_id": "", "obj_c_id": 0.0,
            "obj_c_type": c, "obj_pose_err": [0.3, 0.2, 0.0, 0.0, 0.0, 0.0], "obj_timestamp": Typed(8, 1.0),
            "obj_sources": "lidar"}


def test_viewer_shows_a_running_graph_and_follows_a_move() -> None:
    if shutil.which(CHROMIUM) is None:
        pytest.skip(f"{CHROMIUM} missing (scripts/setup.sh --test installs the Debian package chromium)")
    playwright = pytest.importorskip("playwright.sync_api")
    import zenoh

    # the graph's holder in one session, the viewer's replica (joined) in another
    s1 = zenoh.open(zenoh_config(["tcp/127.0.0.1:17530"], []))
    s2 = zenoh.open(zenoh_config(["tcp/127.0.0.1:0"], ["tcp/127.0.0.1:17530"]))
    holder = Participant(s1, DsrSection(graph="view", agent_id=1, join_timeout=0.0))
    g = holder.graph
    root = g.insert_node("root", "world")
    person = g.insert_node("person", "person_3", _obj_attrs(3, "person", 0.9))
    g.insert_or_assign_rt(root, person, [2000, 1000, 0], [0, 0, 0])
    chair = g.insert_node("chair", "chair_4", _obj_attrs(4, "chair", 0.7))
    g.insert_or_assign_rt(root, chair, [1000, -1500, 0], [0, 0, 0])
    robot = g.insert_node("omnirobot", "robot")
    g.insert_or_assign_rt(root, robot, [0, 0, 0], [0, 0, 0.5])
    holder.replica.flush()
    time.sleep(0.3)
    viewer_side = Participant(s2, DsrSection(graph="view", agent_id=2, join_timeout=3.0))
    server = ViewerServer(viewer_side.graph, "127.0.0.1", 0, refresh_period=0.1).start()
    try:
        assert server.host == "127.0.0.1"
        req = urllib.request.Request(server.url + "api/graph", data=b"{}", method="POST")
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(req, timeout=5)
        assert err.value.code == 405  # read-only
        with playwright.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=[
                "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"])
            try:
                page = browser.new_page(viewport={"width": 1200, "height": 800})
                page.goto(server.url)
                page.wait_for_selector('#top-view g.obj[data-name="person_3"]', timeout=10_000)
                objs = page.locator("#top-view g.obj")
                assert objs.count() == 2
                person_el = page.locator('#top-view g.obj[data-name="person_3"]')
                assert person_el.get_attribute("data-x") == "2.000"
                assert person_el.get_attribute("data-y") == "1.000"
                assert "person" in person_el.locator("text.label").text_content()
                box = person_el.locator("rect.uncertainty")
                assert float(box.get_attribute("width")) > 0 and float(box.get_attribute("height")) > 0
                # the box is 2 ex tall and 2 ey wide on screen (x drawn up): 0.6 m vs 0.4 m
                assert float(box.get_attribute("height")) / float(box.get_attribute("width")) == \
                    pytest.approx(1.5, rel=0.01)
                assert page.locator("#graph-view g.node").count() == 4
                assert page.locator('#graph-view g.edge[data-type="RT"]').count() == 3
                assert page.locator("#top-view g.robot").count() == 1
                # the person moves in the holder's replica; the page follows (replication + SSE)
                g.insert_or_assign_rt(root, person, [3500, -500, 0], [0, 0, 0])
                page.wait_for_function(
                    """() => { const e = document.querySelector('#top-view g.obj[data-name="person_3"]');
                               return e && e.getAttribute('data-x') === '3.500'; }""", timeout=10_000)
                assert person_el.get_attribute("data-y") == "-0.500"
                # and a removed object disappears
                g.delete_node(chair)
                page.wait_for_function(
                    "() => document.querySelectorAll('#top-view g.obj').length === 1", timeout=10_000)
                assert page.locator("#status").inner_text() == "live"
            finally:
                browser.close()
    finally:
        server.stop()
        viewer_side.close()
        holder.close()
        s2.close()
        s1.close()


def test_a_refused_request_closes_and_head_sends_no_stream() -> None:
    import socket

    from mmr.dsr.graph import Graph

    g = Graph(1)
    g.insert_node("root", "world")
    server = ViewerServer(g, "127.0.0.1", 0, refresh_period=0.1).start()
    try:
        # a POST whose body is itself a request: answered 405 once, the body never taken for a GET
        smuggled = b"GET /index.html HTTP/1.1\r\nHost: x\r\n\r\n"
        with socket.create_connection((server.host, server.port), timeout=5) as s:
            s.sendall(b"POST /api/graph HTTP/1.1\r\nHost: x\r\nContent-Length: %d\r\n\r\n" % len(smuggled)
                      + smuggled)
            got = b""
            while chunk := s.recv(4096):
                got += chunk
        assert got.startswith(b"HTTP/1.1 405") and got.count(b"HTTP/1.1 ") == 1
        # HEAD of the event stream: its headers, and no never-ending body
        with socket.create_connection((server.host, server.port), timeout=5) as s:
            s.sendall(b"HEAD /api/events HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
            got = b""
            while chunk := s.recv(4096):
                got += chunk
        assert got.startswith(b"HTTP/1.1 200") and b"text/event-stream" in got and got.endswith(b"\r\n\r\n")
    finally:
        server.stop()


def test_a_client_that_goes_away_leaves_no_traceback(capsys: pytest.CaptureFixture[str]) -> None:
    import socket
    import struct

    from mmr.dsr.graph import Graph

    g = Graph(1)
    g.insert_node("root", "world")
    server = ViewerServer(g, "127.0.0.1", 0, refresh_period=0.05).start()
    try:
        for _ in range(3):  # a request cut off by a reset (SO_LINGER 0) while the server reads it
            s = socket.create_connection((server.host, server.port), timeout=5)
            s.sendall(b"GET /api/graph HTTP/1.1\r\nHost: x\r\n")
            time.sleep(0.1)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            s.close()
            time.sleep(0.2)
    finally:
        server.stop()
    assert "Traceback" not in capsys.readouterr().err
