"""`mmr replay FILE`: publishes a recording again over Zenoh, in its recorded order and pace: an MCAP
recording of this project, the laser scans of a ROS 1 or ROS 2 bag (`--laser-topic`), or a ROS 2 bag's
topics as zenoh-bridge-ros2dds publishes them (`--bridge`), so the running components work on recorded
data as on a robot."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING

from mmr.commands import key_expression, non_negative_number, port_number

if TYPE_CHECKING:
    from mmr.experiment.recording import Record


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "replay", help="replay an MCAP recording, or a ROS bag's laser scans, over Zenoh",
        description="Publishes the recorded messages again, in recorded order, paced by their recorded "
                    "arrival times. --streams raw (default) replays the sensors' raw data, odometry and "
                    "ground truth, so the running components recompute everything; objects replays the "
                    "generators' objects, so only the MPI recomputes (the same inputs in the same order "
                    "give the same fused output: the MPI runs on perception time); all replays everything. "
                    "With --laser-topic the file is a ROS 1 .bag or a ROS 2 bag folder: its LaserScans are "
                    "published as the laser driver would, paced by their stamps. With --bridge the file is a "
                    "ROS 2 bag: its topics are published as zenoh-bridge-ros2dds would (CDR on the topic's "
                    "name without the leading '/'), for the ROS 2 adapters of etc/ros2_robot.toml.")
    p.add_argument("file", type=Path,
                   help="an MCAP file from `mmr record`, `mmr experiment --record` or the demo; or a ROS bag")
    p.add_argument("--streams", choices=["raw", "objects", "all"], default=None,
                   help="which streams of an MCAP recording (default raw)")
    p.add_argument("--speed", type=non_negative_number, default=1.0,
                   help="replay speed factor (0 = as fast as possible: a component with a bounded queue, "
                        "as the LIDAR's 50 scans, drops and counts what it cannot keep up with)")
    p.add_argument("--port", type=port_number,
                   default=7447, help="the deployment's Zenoh hub port (default 7447)")
    p.add_argument("--wait", type=non_negative_number, default=2.0,
                   help="seconds to wait for a first subscriber before the first message (default 2); "
                        "the other keys then get half a second more, and those without one are named")
    bag = p.add_argument_group("ROS bags")
    bag.add_argument("--laser-topic", help="the bag's sensor_msgs/LaserScan topic, e.g. /scan")
    bag.add_argument("--laser-key", default="robot/sensors/laser/front", type=key_expression,
                     help="where the scans go (default robot/sensors/laser/front, etc/lidar_legs.toml's)")
    bag.add_argument("--frame-id", help="the scans' frame instead of the bag's (the LIDAR component "
                                        "checks it: etc/lidar_legs.toml [laser] frame_id)")
    bag.add_argument("--fixed-odom", metavar="KEY", nargs="?", const="robot/odom", type=key_expression,
                     help="also publish, before each scan, odometry of a robot standing at the origin of "
                          "`world` (bags of a sensor that did not move carry none; default key robot/odom)")
    bridge = p.add_argument_group("ROS 2 bags as zenoh-bridge-ros2dds publishes them")
    bridge.add_argument("--bridge", action="store_true",
                        help="publish the bag's topics in CDR on their bridge keys (/scan -> scan), paced by "
                             "the bag's record times; a ROS 1 bag: convert it with rosbags-convert first")
    bridge.add_argument("--topic", action="append", default=[], dest="topics", metavar="TOPIC",
                        help="only this topic (repeatable; default every topic of the bag)")
    bridge.add_argument("--key-prefix", default="", type=_prefix,
                        help="put each key under this prefix (a bridge run with a namespace or scope)")
    p.set_defaults(handler=run)


def _prefix(text: str) -> str:
    return key_expression(text) if text else ""


def run(args: argparse.Namespace) -> int:
    from mmr.experiment.recording import read_mcap, replay, select
    from mmr.transport import Transport, TransportConfig, wait_for_subscribers

    latched: dict[str, int] = {}  # key -> messages kept for later subscribers
    try:
        if args.laser_topic and args.streams:
            raise ValueError("--streams is for MCAP recordings; a bag's --laser-topic is its one stream")
        if args.bridge and (args.laser_topic or args.streams):
            raise ValueError("--bridge publishes a ROS 2 bag's own topics; --laser-topic and --streams "
                             "are other modes")
        if (args.topics or args.key_prefix) and not args.bridge:
            raise ValueError("--topic and --key-prefix go with --bridge")
        if args.bridge:
            from mmr.bags import bridge_records, latched_topics

            keys, records = bridge_records(args.file, args.topics, args.key_prefix)
            latched = {keys[t]: n for t, n in latched_topics(args.file).items() if t in keys}
            what = ", ".join(f"{t} as {k}" for t, k in keys.items())
        elif args.laser_topic:
            records, frames = bag_records(args.file, args.laser_topic, args.laser_key, args.frame_id,
                                          args.fixed_odom)
            what = f"{args.laser_topic} in frame {', '.join(frames)} as {args.laser_key}"
            what += " with fixed odometry" if args.fixed_odom else ""
        else:
            _refuse_bag(args.file)
            records = select(read_mcap(args.file), args.streams or "raw")
            what = args.streams or "raw"
    except (ValueError, RuntimeError) as err:  # RecordingError, BagError: name the file and what is wrong
        print(f"mmr replay: {err}", file=sys.stderr)
        return 2
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    with Transport(TransportConfig(port=args.port), role="spoke", timestamping=bool(latched)) as tr:
        # declared first, and matched, so that the first messages are not published into the void
        wanted = keys.values() if args.bridge else (r.key for r in records)
        pubs = {key: tr.publisher(key, block=True) for key in dict.fromkeys(wanted) if key not in latched}
        alone = wait_for_subscribers(pubs, args.wait, stop=stop)
        # a latched topic (/tf_static) is kept for subscribers that come later, as the bridge keeps it
        pubs.update({key: tr.latched_publisher(key, keep=max(1, n)) for key, n in latched.items()})
        if alone:
            print(f"no subscriber for {', '.join(alone)}; sent anyway", file=sys.stderr)
        count = "" if args.bridge else f"{len(records)} "
        print(f"replaying {count}messages ({what}) from {args.file} at speed {args.speed}")
        try:
            n = replay(records, lambda key, payload: pubs[key].put(payload), speed=args.speed, stop=stop)
        except RuntimeError as err:  # BagError: a bag damaged in the middle
            print(f"mmr replay: {err}", file=sys.stderr)
            return 1
        tr.close(linger=0.2)  # the last messages leave before the session closes
    print(f"published {n} messages")
    return 130 if stop.is_set() else 0


def bag_records(path: Path, topic: str, key: str, frame_id: str | None,
                odom_key: str | None) -> tuple[list[Record], list[str]]:
    """The LaserScans of a bag's `topic` as records of `key` (and, with `odom_key`, an Odometry at the
    origin of `world` with each scan's stamp, sent up to 20 ms before it: two keys keep no order between
    them, and a scan that overtook its pose would be rejected as `no_odometry`), timed by their stamps;
    and the frames the scans are published in."""
    from components.lidar_legs_cpp.bags import iter_scans
    from mmr import messages as m
    from mmr.experiment.recording import Record

    records: list[Record] = []
    frames: set[str] = set()
    last_ns = -1
    for seq, scan in enumerate(iter_scans(Path(path), topic), 1):
        log_ns = max(int(scan.t * 1e9), last_ns + 2)  # strictly increasing: the replay's order is kept
        if odom_key:
            odom = m.Odometry(header=m.Header(stamp=scan.t, frame_id="world", seq=seq), x=0.0, y=0.0, yaw=0.0)
            ahead = log_ns - 20_000_000  # half-way to it from the scan before, when closer
            if last_ns >= 0:
                ahead = max(ahead, (last_ns + log_ns) // 2)  # after the scan before: log_ns >= last_ns + 2
            records.append(Record(ahead, odom_key, m.encode(odom)))
        msg = scan.message(seq, frame_id)
        frames.add(msg.header.frame_id)
        records.append(Record(log_ns, key, m.encode(msg)))
        last_ns = log_ns
    return records, sorted(frames)


def _refuse_bag(path: Path) -> None:
    """A ROS bag given without --laser-topic: say which topics it has instead of failing as an MCAP."""
    if path.is_dir() or path.suffix == ".bag":
        from components.lidar_legs_cpp.bags import laser_topics

        raise ValueError(f"{path}: a ROS bag; give --laser-topic (its LaserScan topics: "
                         f"{', '.join(laser_topics(path)) or 'none'})")
