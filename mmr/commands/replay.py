"""`mmr replay FILE.mcap`: publishes a recording again over Zenoh, in its recorded order and pace."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from mmr.commands import port_number


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "replay", help="replay an MCAP recording over Zenoh",
        description="Publishes the recorded messages again, in recorded order, paced by their recorded "
                    "arrival times. --streams raw (default) replays the sensors' raw data, odometry and "
                    "ground truth, so the running components recompute everything; objects replays the "
                    "generators' objects, so only the MPI recomputes (the same inputs in the same order "
                    "give the same fused output: the MPI runs on perception time); all replays everything.")
    p.add_argument("file", type=Path,
                   help="an MCAP file from `mmr record`, `mmr experiment --record` or the demo")
    p.add_argument("--streams", choices=["raw", "objects", "all"], default="raw")
    p.add_argument("--speed", type=float, default=1.0, help="replay speed factor (0 = as fast as possible)")
    p.add_argument("--port", type=port_number,
                   default=7447, help="the deployment's Zenoh hub port (default 7447)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from mmr.experiment.recording import read_mcap, replay, select
    from mmr.transport import Transport, TransportConfig

    try:
        records = select(read_mcap(args.file), args.streams)
    except ValueError as err:  # RecordingError names the file and what is wrong
        print(f"mmr replay: {err}", file=sys.stderr)
        return 2
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    with Transport(TransportConfig(port=args.port), role="spoke") as tr:
        pubs = {}

        def publish(key: str, payload: bytes) -> None:
            pub = pubs.get(key)
            if pub is None:
                pub = pubs[key] = tr.publisher(key, block=True)
            pub.put(payload)

        print(f"replaying {len(records)} messages ({args.streams}) from {args.file} at speed {args.speed}")
        n = replay(records, publish, speed=args.speed, stop=stop)
    print(f"published {n} messages")
    return 0 if n == len(records) else 130
