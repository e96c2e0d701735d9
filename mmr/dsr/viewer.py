"""The read-only web viewer: plain HTML and JS (in `web/`) served over HTTP, live over server-sent events.

    GET /             the page: a graph view and a 2D top view of the fused objects
    GET /api/graph    the graph's JSON view (`view.graph_view`)
    GET /api/events   server-sent events: the JSON view each time the graph changed (at most every
                      `refresh_period` s)

Only GET and HEAD are answered (anything else gets 405): the viewer never writes to the graph. It binds to
127.0.0.1 by default; port 0 picks a free port (`ViewerServer.port` tells which).
"""

from __future__ import annotations

import json
import logging
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

from mmr.dsr.graph import Graph
from mmr.dsr.rt import RTTree
from mmr.dsr.view import graph_view

log = logging.getLogger("mmr.dsr.viewer")
WEB = Path(__file__).with_name("web")
_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
          ".css": "text/css; charset=utf-8"}


class ViewerServer:
    def __init__(self, graph: Graph, host: str = "127.0.0.1", port: int = 8770, *,
                 refresh_period: float = 0.2) -> None:
        self.graph = graph
        self.rt = RTTree(graph)
        self.refresh_period = refresh_period
        self._stop = threading.Event()
        self._cache: tuple[int, bytes] = (-1, b"")
        self._cache_lock = threading.Lock()
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, fmt: str, *args: Any) -> None:
                log.debug("%s " + fmt, self.address_string(), *args)

            def do_GET(self) -> None:
                server._get(self)

            def do_HEAD(self) -> None:
                server._get(self, head=True)

            def _refuse(self) -> None:
                # the request's body is not read, so the connection is closed after the answer: its
                # bytes must not be taken for the next request
                self.send_response(405, "read-only viewer")
                self.send_header("Allow", "GET, HEAD")
                self.send_header("Content-Length", "0")
                self.send_header("Connection", "close")
                self.end_headers()
                self.close_connection = True

            do_POST = do_PUT = do_DELETE = do_PATCH = _refuse

        class Server(ThreadingHTTPServer):
            def handle_error(self, request: Any, client_address: Any) -> None:
                if isinstance(sys.exc_info()[1], ConnectionError):  # a client that went away
                    log.debug("viewer: client %s went away", client_address)
                    return
                super().handle_error(request, client_address)

        self.httpd = Server((host, port), Handler)
        self.httpd.daemon_threads = True
        self.host, self.port = self.httpd.server_address[0], self.httpd.server_address[1]
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="dsr-viewer", daemon=True)

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    def start(self) -> ViewerServer:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self.httpd.shutdown()
        self.httpd.server_close()

    def view_json(self) -> tuple[int, bytes]:
        with self._cache_lock:
            version = self.graph.version
            if self._cache[0] != version:
                self._cache = (version, json.dumps(graph_view(self.graph, self.rt)).encode())
            return self._cache

    def _get(self, h: BaseHTTPRequestHandler, head: bool = False) -> None:
        path = h.path.split("?", 1)[0]
        if path == "/api/events":
            if head:  # the headers of the stream, without the stream
                h.send_response(200)
                h.send_header("Content-Type", "text/event-stream")
                h.send_header("Content-Length", "0")
                h.end_headers()
                return
            self._events(h)
            return
        if path == "/api/graph":
            body, ctype = self.view_json()[1], "application/json"
        else:
            name = "index.html" if path in ("/", "") else path.lstrip("/")
            f = WEB / name
            if "/" in name or f.suffix not in _TYPES or not f.is_file():
                h.send_response(404)
                h.send_header("Content-Length", "0")
                h.end_headers()
                return
            body, ctype = f.read_bytes(), _TYPES[f.suffix]
        h.send_response(200)
        h.send_header("Content-Type", ctype)
        h.send_header("Content-Length", str(len(body)))
        h.send_header("Cache-Control", "no-store")
        h.end_headers()
        if not head:
            h.wfile.write(body)

    def _events(self, h: BaseHTTPRequestHandler) -> None:
        h.send_response(200)
        h.send_header("Content-Type", "text/event-stream")
        h.send_header("Cache-Control", "no-store")
        h.send_header("Connection", "close")
        h.end_headers()
        h.close_connection = True
        sent = -1
        last_beat = time.monotonic()
        try:
            while not self._stop.is_set():
                if self.graph.version != sent:
                    sent, body = self.view_json()
                    h.wfile.write(b"data: " + body + b"\n\n")
                    h.wfile.flush()
                    last_beat = time.monotonic()
                elif time.monotonic() - last_beat > 10.0:
                    h.wfile.write(b": keep-alive\n\n")
                    h.wfile.flush()
                    last_beat = time.monotonic()
                self._stop.wait(self.refresh_period)
        except (BrokenPipeError, ConnectionResetError):
            return
