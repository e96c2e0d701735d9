"""`mmr echo [KEY]`: the mmr messages on a key expression as they arrive, one line each (or JSON), as
`ros2 topic echo` does for a topic: what a new sensor publishes, what the MPI makes of it. With `--ros2
TYPE`, the ROS 2 messages (CDR) on keys of zenoh-bridge-ros2dds instead: what the ROS 2 adapters read and
what components.ros2_markers sends back."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import threading
import time
from typing import Any

from mmr.commands import count_number, key_expression, non_negative_number, port_number


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("echo", help="print the messages on a key expression as they arrive",
                              description="Prints the mmr messages on a key expression as they arrive, "
                              "one line each (or JSON), as `ros2 topic echo` does; with --ros2 TYPE, ROS 2 "
                              "messages in CDR (the keys of zenoh-bridge-ros2dds). Undecodable payloads "
                              "are named on stderr and counted, never a crash.")
    p.add_argument("key", nargs="?", default="robot/mpi/objects", type=key_expression,
                   help="Zenoh key expression (default robot/mpi/objects, the fused set; e.g. "
                        "'robot/objects/*', 'robot/status/*')")
    p.add_argument("--port", type=port_number, default=7447,
                   help="the deployment's hub port (default 7447)")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="explicit Zenoh endpoint instead of the loopback port, e.g. tcp/10.0.0.2:7447")
    p.add_argument("--count", type=count_number, default=0,
                   help="stop after this many messages (default 0: no limit)")
    p.add_argument("--duration", type=non_negative_number, default=0.0,
                   help="stop after this many seconds (0: Ctrl-C)")
    p.add_argument("--json", action="store_true",
                   help="one JSON object per message (arrays as dtype and shape)")
    p.add_argument("--ros2", metavar="TYPE", type=_ros2_type,
                   help="decode the payloads as this ROS 2 message type in CDR, e.g. "
                        "geometry_msgs/msg/PoseArray on mmr/persons, sensor_msgs/msg/LaserScan on scan")
    p.set_defaults(handler=run)


def _ros2_type(text: str) -> str:
    from mmr.ros2 import typestore

    if text not in typestore().types:
        kind = text.rsplit("/", 1)[-1]
        near = sorted(t for t in typestore().types if t.endswith(f"/{kind}"))
        hint = f"; did you mean {', '.join(near)}?" if near else " (e.g. sensor_msgs/msg/LaserScan)"
        raise argparse.ArgumentTypeError(f"{text!r} is not a ROS 2 message type{hint}")
    return text


CDR_HEADERS = (b"\x00\x01\x00\x00", b"\x00\x00\x00\x00")
"""The encapsulation a CDR payload starts with (little- and big-endian plain CDR): what a ROS 2 message
on a bridge key looks like to a reader of mmr messages."""


def run(args: argparse.Namespace) -> int:
    from mmr import messages
    from mmr.messages import MessageError
    from mmr.transport import Transport, TransportConfig, with_overrides

    try:
        config = with_overrides(TransportConfig(port=args.port), listen=["tcp/127.0.0.1:0"] if args.connect
                                else None, connect=list(args.connect) if args.connect else None)
    except ValueError as err:
        print(f"mmr echo: {err}", file=sys.stderr)
        return 2
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    lock = threading.Lock()
    seen = {"messages": 0, "undecodable": 0}
    named: set[str] = set()  # keys whose undecodable payloads were said (once each: 'dsr/**' floods)

    def line_of(key: str, payload: bytes) -> str:
        """The line printed for a payload; MessageError when it is not what is expected."""
        if args.ros2:
            from mmr.ros2 import decode_cdr

            msg = decode_cdr(payload, args.ros2)
            return json.dumps({"key": key, **plain(msg)}) if args.json else f"{key}  {ros_summary(msg)}"
        try:
            msg = messages.decode_any(payload)
        except MessageError as err:
            if payload[:4] in CDR_HEADERS:
                raise MessageError("a ROS 2 message (CDR), not an mmr message: give its type with --ros2 "
                                   "TYPE, e.g. --ros2 geometry_msgs/msg/PoseArray") from err
            raise
        return json.dumps({"key": key, **plain(msg)}) if args.json else f"{key}  {summary(msg)}"

    def on_sample(sample: Any) -> None:
        key = str(sample.key_expr)
        try:
            line = line_of(key, sample.payload.to_bytes())
        except MessageError as err:
            with lock:
                seen["undecodable"] += 1
                first = key not in named
                named.add(key)
            if first:
                print(f"{key}: {err} (said once per key; counted)", file=sys.stderr, flush=True)
            return
        with lock:
            if stop.is_set():
                return
            try:
                print(line, flush=True)
            except BrokenPipeError:  # `mmr echo | head`: the reader is gone, so is the point
                stop.set()
                return
            seen["messages"] += 1
            if args.count and seen["messages"] >= args.count:
                stop.set()

    with Transport(config, role="spoke") as tr:
        tr.subscriber(args.key, on_sample)
        end = time.monotonic() + args.duration if args.duration > 0 else float("inf")
        while not stop.is_set() and time.monotonic() < end:
            stop.wait(0.1)
    try:
        sys.stdout.flush()
    except BrokenPipeError:  # as Python's docs advise: no second error at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    print(f"{seen['messages']} messages, {seen['undecodable']} undecodable", file=sys.stderr)
    return 0



def summary(msg: Any) -> str:
    """One line: the message's kind, stamp and what matters in it."""
    from mmr import messages as m

    head = str(type(msg).__struct_config__.tag)
    header = getattr(msg, "header", None)
    if header is not None:
        head += f" t={header.stamp:.3f} {header.frame_id}"
    if isinstance(msg, (m.DetectedObjects, m.FusedSet)):
        objs = "; ".join(_object(o) for o in msg.objects)
        extra = f" iteration {msg.iteration}" if isinstance(msg, m.FusedSet) else ""
        return f"{head}{extra}: {len(msg.objects)} objects{': ' + objs if objs else ''}"
    if isinstance(msg, m.FusedEvents):
        evs = ", ".join(f"{e.kind} {e.uid}" + (f" ({e.reason})" if e.reason else "") for e in msg.events)
        return f"{head} iteration {msg.iteration}: {evs}"
    if isinstance(msg, m.Odometry):
        return f"{head}: x {msg.x:.3f} y {msg.y:.3f} yaw {msg.yaw:.3f}"
    if isinstance(msg, m.ComponentStatus):
        return (f"{head} {msg.component}: {msg.state}, received {msg.counters.get('received', 0)}, "
                f"published {msg.counters.get('published', 0)}, rejected {dict(msg.rejected) or 0}")
    if isinstance(msg, m.LaserScan):
        return f"{head}: {msg.ranges.shape[0] if msg.ranges.shape else 0} beams"
    return head


def ros_summary(msg: Any) -> str:
    """One line of a ROS 2 message: its type, stamp and frame, then each field: a value, or the length of
    a sequence (a MarkerArray's markers, a scan's ranges)."""
    import dataclasses

    import numpy as np

    from mmr.ros2 import stamp_seconds

    parts = [str(msg.__msgtype__)]
    header = getattr(msg, "header", None)
    if header is not None:
        parts.append(f"t={stamp_seconds(header):.3f} {header.frame_id}")
    for field in dataclasses.fields(msg):
        if field.name in ("header", "__msgtype__"):
            continue
        value = getattr(msg, field.name)
        if isinstance(value, (list, tuple, np.ndarray)):
            where = [_xy(v) for v in value[:3]] if isinstance(value, list) else []
            shown = ", ".join(w for w in where if w)
            parts.append(f"{field.name}: {len(value)}" + (f" [{shown}{', ...' if len(value) > 3 else ''}]"
                                                          if shown else ""))
        elif isinstance(value, (int, float, str, bool)):
            shown = f"{value:.3f}" if isinstance(value, float) else repr(value)
            parts.append(f"{field.name}={shown}")
    return " ".join(parts)


def _xy(item: Any) -> str:
    """Where a ROS message item is, for a summary: a pose's or a marker's (x, y); "" for anything else."""
    position = getattr(item, "position", None) or getattr(getattr(item, "pose", None), "position", None)
    if not (hasattr(position, "x") and hasattr(position, "y")):
        return ""
    return f"({position.x:.2f}, {position.y:.2f})"


def _object(o: Any) -> str:
    uid = f"#{o.uid} " if hasattr(o, "uid") else ""
    return f"{uid}{o.type} {o.id} ({o.pose[0]:.2f}, {o.pose[1]:.2f}) c_type {o.c_type:.2f}"


def plain(value: Any) -> Any:
    """`value` as JSON-ready builtins, with each Array's bytes summarised by their count and non-finite
    numbers as the strings "nan", "inf", "-inf" (strict JSON has none; a bad value is what one looks for)."""
    import dataclasses

    import msgspec
    import numpy as np

    from mmr.messages import Array

    if isinstance(value, Array):
        return {"dtype": value.dtype, "shape": list(value.shape), "bytes": len(value.data)}
    if isinstance(value, msgspec.Struct):
        out = {f: plain(getattr(value, f)) for f in value.__struct_fields__}
        tag = value.__struct_config__.tag
        return {"kind": tag, **out} if isinstance(tag, str) else out
    if dataclasses.is_dataclass(value) and not isinstance(value, type):  # a ROS 2 message (rosbags)
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, np.ndarray):  # a ROS 2 message's array: its numbers, unless it is large
        if value.size > 64:
            return {"dtype": str(value.dtype), "shape": list(value.shape)}
        return [plain(v) for v in value.tolist()]  # nested lists for 2D; non-finite numbers as strings
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, bytes):
        return {"bytes": len(value)}
    if isinstance(value, float) and not math.isfinite(value):  # JSON has no NaN: said as a string
        return str(value)
    return value
