"""Benchmark of the DSR graph (issue 7), each figure beside the raw Zenoh round trip of the same payloads
measured in the same run between the same two processes:

1. attribute updates replicated between two processes (target >= 20,000/s): this process updates
   attributes of 1,000 nodes; a reader process holding a replica reports when the last one arrived.
   Baseline: the same delta batches, already encoded, sent raw to an echo process.
2. a participant joining a 10,000-node graph (target < 1 s): a holder process has 10,000 nodes shaped
   like the bridge's (9 attributes and an RT edge each); this process joins. Baseline: a raw Zenoh get
   of a payload of the same size from a plain queryable in the holder.
3. the graph-store agent (`python -m agents.dsr_bridge`) at 1,000 events/s (target: keeps up), then
   in a burst: events/s from first publish to the Ack of the last iteration. Baseline: the same
   FusedEvents payloads through the raw echo process.

    .venv/bin/python -m benchmarks dsr
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

PORT = 17590
ROOT = Path(__file__).resolve().parents[1]


def _session(listen: list[str], connect: list[str]) -> Any:
    import zenoh

    from mmr.dsr.transport import zenoh_config
    return zenoh.open(zenoh_config(listen, connect))


def _spawn(*args: str) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-m", "benchmarks.bench_dsr", *args], cwd=ROOT,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline()  # type: ignore[union-attr]
    if line.strip() != "ready":
        raise RuntimeError(f"bench peer {args}: {line!r}")
    return proc


# ---- peers (run as subprocesses) -------------------------------------------------------------------

def peer_echo(port: int) -> None:
    """Raw Zenoh: each message on bench/in is answered on bench/out with its sequence number."""
    import zenoh
    s = _session(["tcp/127.0.0.1:0"], [f"tcp/127.0.0.1:{port}"])
    out = s.declare_publisher("bench/out", congestion_control=zenoh.CongestionControl.BLOCK)
    n = [0]

    def cb(sample: Any) -> None:
        sample.payload.to_bytes()
        n[0] += 1
        out.put(str(n[0]).encode())
    s.declare_subscriber("bench/in", cb)
    print("ready", flush=True)
    sys.stdin.readline()
    s.close()


def peer_reader(port: int) -> None:
    """A replica of graph `bench`; reports on bench/done when node `sentinel` has attribute seq == -1."""
    import zenoh

    from mmr.dsr.participant import DsrSection, Participant
    s = _session(["tcp/127.0.0.1:0"], [f"tcp/127.0.0.1:{port}"])
    p = Participant(s, DsrSection(graph="bench", agent_id=2, join_timeout=2.0, digest_period=5.0))
    done = s.declare_publisher("bench/done", congestion_control=zenoh.CongestionControl.BLOCK)

    def on_attrs(nid: int, names: list[str]) -> None:
        n = p.graph.find_node(nid)
        if n is not None and n.name == "sentinel" and n.get("seq") is not None:
            done.put(str(n.get("seq")).encode())
    p.graph.node_attrs_updated.connect(on_attrs)
    print("ready", flush=True)
    sys.stdin.readline()
    p.close()
    s.close()


def peer_holder(port: int, n: int) -> None:
    """Holds graph `bench_join` with n bridge-like nodes; also a raw queryable of the same size."""
    from mmr.dsr.graph import Typed
    from mmr.dsr.ops import DeltaBatch, encode
    from mmr.dsr.participant import DsrSection, Participant
    s = _session([f"tcp/127.0.0.1:{port}"], [])
    p = Participant(s, DsrSection(graph="bench_join", agent_id=3, join_timeout=0.0, digest_period=60.0))
    g = p.graph
    root = g.insert_node("root", "world")
    for i in range(n):
        nid = g.insert_node("person", f"person_{i}", {
            "obj_uid": Typed(7, i), "obj_id": f"id{i}", "obj_type": "person", "obj_c_id": 0.5,
            "obj_c_type": 0.8, "obj_pose_err": [0.1, 0.1, 0.0, 0.1, 0.0, 0.0], "obj_timestamp": Typed(8, 1.0),
            "obj_sources": "lidar,vision"})
        g.insert_or_assign_rt(root, nid, [i * 1.0, 2.0, 0.0], [0.0, 0.0, 0.1])
    p.replica.flush()
    # the size of the answer, computed apart: the replica's own snapshot cache stays cold for the join
    size = len(encode(DeltaBatch(graph="bench_join", sender=3, ops=g.all_ops(), snapshot=True)))
    blob = bytes(size)
    s.declare_queryable("bench/raw", lambda q: q.reply(q.key_expr, blob))
    print("ready", flush=True)
    print(size, flush=True)
    sys.stdin.readline()
    p.close()
    s.close()


# ---- measurements ------------------------------------------------------------------------------------

class _Counter:
    def __init__(self) -> None:
        self.n = 0
        self.last = b""
        self.event = threading.Event()
        self.target = -1

    def __call__(self, sample: Any) -> None:
        self.n += 1
        self.last = sample.payload.to_bytes()
        if self.n >= self.target > 0 or self.last == b"-1":
            self.event.set()


def _raw_echo_seconds(s: Any, payloads: list[bytes], port: int) -> float:
    """The baseline: seconds for `payloads`, already encoded, to go through a raw Zenoh echo peer and back."""
    import zenoh

    echo = _spawn("echo", str(port))
    back = _Counter()
    back.target = len(payloads)
    s.declare_subscriber("bench/out", back)
    pub = s.declare_publisher("bench/in", congestion_control=zenoh.CongestionControl.BLOCK)
    time.sleep(1.0)
    t0 = time.perf_counter()
    for p in payloads:
        pub.put(p)
    back.event.wait(60)
    seconds = time.perf_counter() - t0
    echo.stdin.write("\n")  # type: ignore[union-attr]
    echo.stdin.flush()  # type: ignore[union-attr]
    echo.wait(10)
    return seconds


def bench_updates(updates: int = 100_000, nodes: int = 1000) -> tuple[float, float]:
    from mmr.dsr.ops import DeltaBatch, NodeAttrOp, encode
    from mmr.dsr.participant import DsrSection, Participant
    s = _session([f"tcp/127.0.0.1:{PORT}"], [])
    me = Participant(s, DsrSection(graph="bench", agent_id=1, join_timeout=0.0, digest_period=5.0))
    g = me.graph
    ids = [g.insert_node("object", f"o{i}", {"x": 0.0}) for i in range(nodes)]
    sentinel = g.insert_node("object", "sentinel")
    reader = _spawn("reader", str(PORT))
    done = _Counter()
    s.declare_subscriber("bench/done", done)
    time.sleep(1.0)
    t0 = time.perf_counter()
    for i in range(updates):
        g.update_node_attrs(ids[i % nodes], {"x": float(i)})
    g.update_node_attrs(sentinel, {"seq": -1})
    ok = done.event.wait(60)
    dsr_s = time.perf_counter() - t0
    reader.stdin.write("\n")  # type: ignore[union-attr]
    reader.stdin.flush()  # type: ignore[union-attr]
    reader.wait(10)
    if not ok:
        raise RuntimeError("the reader did not get the last update")
    # baseline: the same delta batches, pre-encoded, raw to an echo peer
    batch = me.config.max_batch
    t = g.clock.now()
    payloads = [encode(DeltaBatch(graph="bench", sender=1, ops=[
        NodeAttrOp(ids[(i + j) % nodes], "x", t + i + j, 1, 2, float(i + j), True)
        for j in range(min(batch, updates - i))])) for i in range(0, updates, batch)]
    raw_s = _raw_echo_seconds(s, payloads, PORT)
    me.close()
    s.close()
    return updates / dsr_s, updates / raw_s


def bench_join(n: int = 10_000) -> tuple[float, float, int, float]:
    from mmr.dsr.participant import DsrSection, Participant
    holder = _spawn("holder", str(PORT + 1), str(n))
    size = int(holder.stdout.readline())  # type: ignore[union-attr]
    s = _session(["tcp/127.0.0.1:0"], [f"tcp/127.0.0.1:{PORT + 1}"])
    time.sleep(1.0)
    t0, c0 = time.perf_counter(), time.process_time()
    p = Participant(s, DsrSection(graph="bench_join", agent_id=4, join_timeout=5.0, digest_period=60.0))
    join_s, join_cpu = time.perf_counter() - t0, time.process_time() - c0
    nodes = len(p.graph)
    t0 = time.perf_counter()
    replies = list(s.get("bench/raw", timeout=10.0))
    raw_s = time.perf_counter() - t0
    assert replies and replies[0].ok is not None and len(replies[0].ok.payload.to_bytes()) == size
    p.close()
    holder.stdin.write("\n")  # type: ignore[union-attr]
    holder.stdin.flush()  # type: ignore[union-attr]
    holder.wait(10)
    s.close()
    if nodes != n + 1:
        raise RuntimeError(f"joined with {nodes} nodes, expected {n + 1}")
    return join_s, raw_s, size, join_cpu


def _events_payloads(messages_n: int, per_message: int, objects: int) -> list[bytes]:
    from mmr import messages as m
    out = []
    for k in range(1, messages_n + 1):
        evs = []
        for j in range(per_message):
            uid = ((k - 1) * per_message + j) % objects + 1
            kind = "created" if k * per_message <= objects else "updated"
            evs.append(m.FusedEvent(kind=kind, uid=uid, object=m.FusedObjectMsg(
                id="", c_id=0.0, type="person", c_type=0.8, pose=(uid * 0.01, k * 0.001, 0.0, 0.0, 0.0, 0.0),
                pose_err=(0.1, 0.1, 0.0, 0.1, 0.0, 0.0), t=k * 0.05, uid=uid, sources=["lidar"])))
        out.append(m.encode(m.FusedEvents(header=m.Header(stamp=k * 0.05, frame_id="world"), iteration=k,
                                          events=evs)))
    return out


def bench_bridge(rate: float = 1000.0, seconds: float = 4.0, per_message: int = 50,
                 burst_events: int = 20_000) -> dict[str, float]:
    import zenoh

    from mmr.dsr import ops
    tmp = Path(tempfile.mkdtemp(prefix="bench_dsr_"))
    cfg = tmp / "bridge.toml"
    cfg.write_text(f"""
[component]
name = "dsr_bridge"
robot = "bench"
[transport]
listen = ["tcp/127.0.0.1:0"]
connect = ["tcp/127.0.0.1:{PORT + 2}"]
[dsr]
graph = "bench_bridge"
agent_id = 100
store = "{tmp / 'g.sqlite'}"
join_timeout = 0.2
""")
    s = _session([f"tcp/127.0.0.1:{PORT + 2}"], [])
    acked = {"it": 0, "t": 0.0}
    cond = threading.Condition()

    def on_ack(sample: Any) -> None:
        msg = ops.decode(sample.payload.to_bytes())
        if isinstance(msg, ops.Ack):
            with cond:
                acked["it"] = max(acked["it"], msg.marks.get("mpi_iteration", 0))
                acked["t"] = time.perf_counter()
                cond.notify_all()
    s.declare_subscriber("dsr/bench_bridge/ack/*", on_ack)
    agent = subprocess.Popen([sys.executable, "-m", "agents.dsr_bridge", str(cfg)], cwd=ROOT,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    pub = s.declare_publisher("bench/mpi/events", congestion_control=zenoh.CongestionControl.BLOCK)
    time.sleep(3.0)
    n_paced = int(rate * seconds / per_message)
    payloads = _events_payloads(n_paced + burst_events // per_message, per_message, objects=400)
    paced, burst = payloads[:n_paced], payloads[n_paced:]
    period = per_message / rate
    t0 = time.perf_counter()
    lags = []
    for i, p in enumerate(paced):
        target = t0 + i * period
        while time.perf_counter() < target:
            time.sleep(0.0005)
        pub.put(p)
        lags.append(i + 1 - acked["it"])
    with cond:
        cond.wait_for(lambda: acked["it"] >= n_paced, timeout=30)
    t_paced_end = acked["t"] - t0
    t1 = time.perf_counter()
    for p in burst:
        pub.put(p)
    with cond:
        ok = cond.wait_for(lambda: acked["it"] >= n_paced + len(burst), timeout=60)
    burst_s = acked["t"] - t1
    agent.terminate()
    agent.wait(15)
    # baseline: the same burst payloads through the raw echo peer
    raw_s = _raw_echo_seconds(s, burst, PORT + 2)
    s.close()
    if not ok:
        raise RuntimeError("the bridge did not acknowledge the burst")
    return {"paced_events_per_s": n_paced * per_message / t_paced_end, "paced_seconds": t_paced_end,
            "max_lag_messages": float(max(lags)), "burst_events_per_s": burst_events / burst_s,
            "raw_events_per_s": burst_events / raw_s}


def main() -> None:
    import os
    print(f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores: the figures scale with it)")
    ups, raw_ups = bench_updates()
    print(f"attribute updates replicated between two processes: {ups:,.0f}/s "
          f"(raw Zenoh, same payloads: {raw_ups:,.0f}/s; ratio {ups / raw_ups:.2f}; target >= 20,000/s: "
          f"{'met' if ups >= 20_000 else 'NOT met'})", flush=True)
    join_s, raw_s, size, join_cpu = bench_join()
    print(f"joining a 10,000-node graph: {join_s:.3f} s ({join_cpu:.3f} s of CPU) for {size / 1e6:.1f} MB "
          f"(raw Zenoh get of the same size: {raw_s:.3f} s; ratio {join_s / raw_s:.1f}; target < 1 s: "
          f"{'met' if join_s < 1.0 else 'NOT met'})", flush=True)
    b = bench_bridge()
    print(f"bridge at 1,000 events/s for 4 s: {b['paced_events_per_s']:,.0f} events/s acknowledged "
          f"(all in {b['paced_seconds']:.2f} s; at most {b['max_lag_messages']:.0f} messages of 50 events "
          f"behind)", flush=True)
    print(f"bridge burst: {b['burst_events_per_s']:,.0f} events/s to the Ack of the last "
          f"(raw Zenoh round trip, same payloads: {b['raw_events_per_s']:,.0f} events/s; ratio "
          f"{b['burst_events_per_s'] / b['raw_events_per_s']:.3f}; target >= 1,000/s: "
          f"{'met' if b['burst_events_per_s'] >= 1000 else 'NOT met'})", flush=True)


if __name__ == "__main__":
    role = sys.argv[1] if len(sys.argv) > 1 else ""
    if role == "echo":
        peer_echo(int(sys.argv[2]))
    elif role == "reader":
        peer_reader(int(sys.argv[2]))
    elif role == "holder":
        peer_holder(int(sys.argv[2]), int(sys.argv[3]))
    else:
        main()
