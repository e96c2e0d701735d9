"""An object-stream generator for tests and benchmarks: `python -m mmr.loadgen --port P --count N ...`.

Publishes `DetectedObjects` (one object each) on `<robot>/objects/<source>`, as fast as BLOCK congestion
control allows or paced at `--rate` objects/s (above 2,000/s in 1 ms chunks). The objects are persons
standing at `--places` spots 10 m apart, with a little noise, so the fused set holds one object per spot.
Each object's `t` is the wall clock at publication (time.time()), so a subscriber can measure
publication-to-arrival latency from the fused set's `header.stamp`. `--bad-every K` replaces every K-th
message by a bad one, cycling through truncated bytes, an unknown schema version, a NaN pose and a
confidence of 1.5. Prints one JSON line at the end: {"sent": messages, "valid": valid objects,
"bad": {...}, "seconds": ..., "rate": ..., "t_start": wall time of the first message, "t_end": of the last}.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import time

import msgspec

from mmr import messages
from mmr.commands import count_number, key_segment, non_negative_number, port_number
from mmr.messages import DetectedObjects, Header, ObjectMsg
from mmr.transport import Transport, TransportConfig, wait_for_subscribers

BAD_KINDS = ("malformed", "schema_version", "invalid pose", "invalid c_type")


def make(seq: int, places: int, rng: random.Random, source: str, t: float) -> DetectedObjects:
    k = seq % places
    x, y = 10.0 * (k % 10), 10.0 * (k // 10)
    obj = ObjectMsg(id="unknown", c_id=0.0, type="person", c_type=0.6,
                    pose=(x + rng.gauss(0, 0.03), y + rng.gauss(0, 0.03), 0.0, 0.0, 0.0, 0.0),
                    pose_err=(0.1, 0.1, -1.0, -1.0, -1.0, -1.0), t=t, source=source)
    return DetectedObjects(header=Header(stamp=t, frame_id="world", seq=seq), objects=[obj])


def bad_payload(kind: str, good: DetectedObjects) -> bytes:
    if kind == "malformed":
        return messages.encode(good)[:-7]
    if kind == "schema_version":
        return msgspec.msgpack.encode({**msgspec.to_builtins(good), "v": messages.SCHEMA_VERSION + 1})
    o = good.objects[0]
    if kind == "invalid pose":
        o = msgspec.structs.replace(o, pose=(math.nan, *o.pose[1:]))
    else:
        o = msgspec.structs.replace(o, c_type=1.5)
    return messages.encode(msgspec.structs.replace(good, objects=[o]))


def _delivered(tr: Transport, status_key: str, count: int, timeout: float) -> bool:
    """Waits until the component's status counts `count` received messages (True) or `timeout` passes."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for sample in tr.get(status_key, timeout=1.0):
            try:
                st = messages.decode(sample.payload.to_bytes(), messages.ComponentStatus)
            except messages.MessageError:
                continue
            if st.counters.get("received", 0) + st.counters.get("dropped", 0) >= count:
                return True
        time.sleep(0.05)
    return False


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mmr.loadgen", description=__doc__.splitlines()[0])
    p.add_argument("--port", type=port_number, default=7447)
    p.add_argument("--robot", default="robot", type=key_segment)
    p.add_argument("--source", default="loadgen", type=key_segment)
    p.add_argument("--count", type=count_number, default=1000, help="messages to send")
    p.add_argument("--rate", type=non_negative_number, default=0.0, help="objects/s (0: as fast as possible)")
    p.add_argument("--places", type=int, default=50, help="distinct persons (spots 10 m apart)")
    p.add_argument("--bad-every", type=count_number, default=0,
                   help="every K-th message is a bad one (0: none)")
    p.add_argument("--wait-match", type=non_negative_number, default=10.0,
                   help="seconds to wait for a subscriber")
    p.add_argument("--clock", choices=("wall", "sim"), default="wall",
                   help="object times: wall clock (epoch seconds), or seconds since the first message "
                        "(a simulation's clock)")
    p.add_argument("--wait-for", metavar="COMPONENT",
                   help="before closing, wait until <robot>/status/COMPONENT has received every message "
                        "(Zenoh drops what is still queued for a slow receiver when a session closes)")
    p.add_argument("--linger", type=non_negative_number, default=60.0,
                   help="at most this long (s) for --wait-for")
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)

    rng = random.Random(args.seed)
    with Transport(TransportConfig(port=args.port), role="spoke") as tr:
        key = f"{args.robot}/objects/{args.source}"
        pub = tr.publisher(key)
        if wait_for_subscribers({key: pub}, args.wait_match):
            print(f"loadgen: no subscriber on {key}", file=sys.stderr)
            return 1
        time.sleep(0.2)  # the matching subscriber's other declarations settle
        bad: dict[str, int] = dict.fromkeys(BAD_KINDS, 0)
        valid = 0
        t_start = time.time()
        start = time.perf_counter()
        period = 1.0 / args.rate if args.rate > 0 else 0.0
        # Message `seq` is due at start + seq * period and never leaves before that. time.sleep wakes up to
        # ~0.1 ms late, so the loop sleeps until `spin` before the due time and busy-waits the rest. Above
        # 2,000/s (period < 0.5 ms) that would spin a core nearly all the time, so there it sleeps at
        # least `chunk` at once and on waking sends every message that has come due: the same average
        # rate, in bursts of a few messages, each a millisecond or so late.
        spin, chunk = 0.0003, 0.001
        for seq in range(args.count):
            if period:
                target = start + seq * period
                while (now := time.perf_counter()) < target:
                    if period < 0.0005:
                        time.sleep(max(chunk, target - now))
                    elif target - now > spin:
                        time.sleep(target - now - spin)
            stamp = time.time() if args.clock == "wall" else time.perf_counter() - start
            msg = make(seq, args.places, rng, args.source, stamp)
            if args.bad_every and seq % args.bad_every == args.bad_every - 1:
                kind = BAD_KINDS[(seq // args.bad_every) % len(BAD_KINDS)]
                bad[kind] += 1
                pub.put(bad_payload(kind, msg))
            else:
                valid += 1
                pub.put(messages.encode(msg))
        seconds = time.perf_counter() - start
        t_end = time.time()
        if args.wait_for:
            if not _delivered(tr, f"{args.robot}/status/{args.wait_for}", args.count, args.linger):
                print(f"loadgen: {args.wait_for} did not receive all {args.count} messages within "
                      f"{args.linger} s", file=sys.stderr)
        else:
            tr.close(linger=0.1)  # the last samples leave
    print(json.dumps({"sent": args.count, "valid": valid, "bad": bad, "seconds": seconds,
                      "rate": args.count / seconds if seconds > 0 else 0.0, "t_start": t_start,
                      "t_end": t_end}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
