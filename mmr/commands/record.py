"""`mmr record OUT.mcap`: every stream of a robot into an MCAP file, until Ctrl-C or --duration."""

from __future__ import annotations

import argparse
import signal
import threading
import time
from pathlib import Path

from mmr.commands import key_expression, key_segment, non_negative_number, port_number


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("record", help="record every stream of a robot to an MCAP file",
                              description="Subscribes to <robot>/** (or --keys) and writes every message, "
                                          "as it travelled, to an MCAP file (one channel per key).")
    p.add_argument("out", type=Path, help="the MCAP file to write")
    p.add_argument("--robot", default="robot", type=key_segment, help="the robot's name (default robot)")
    p.add_argument("--keys", default=None, type=key_expression,
                   help="key expression to record (default <robot>/**)")
    p.add_argument("--duration", type=non_negative_number, default=0.0,
                   help="wall seconds to record (default: until Ctrl-C)")
    p.add_argument("--port", type=port_number,
                   default=7447, help="the deployment's Zenoh hub port (default 7447)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from mmr.experiment.recording import Recorder
    from mmr.transport import Transport, TransportConfig

    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    recorder = Recorder()
    keys = args.keys or f"{args.robot}/**"
    with Transport(TransportConfig(port=args.port), role="spoke") as tr:
        tr.subscriber(keys, recorder.callback)
        print(f"recording {keys} (port {args.port}) to {args.out}; Ctrl-C to stop", flush=True)
        end = time.monotonic() + args.duration if args.duration > 0 else float("inf")
        while not stop.is_set() and time.monotonic() < end:
            stop.wait(0.2)
    n = recorder.write_mcap(args.out)
    print(f"wrote {n} messages to {args.out}")
    return 0
