"""`mmr ros2 mounts`: a ROS 2 robot's transforms (/tf_static, /tf) as the sensor mounts of this system's
configs, from a ROS 2 bag or live over zenoh-bridge-ros2dds, printed as the `--set` args of
etc/ros2_robot.toml's entries (a fixed mount is configuration; only the camera adapter follows /tf,
for a camera on a moving head)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from mmr.commands import non_negative_number, port_number

TF_TOPICS = ("/tf_static", "/tf")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("ros2", help="tools for a ROS 2 robot (mounts from its TF)",
                              description="Tools for running this system on a ROS 2 robot.")
    sub = p.add_subparsers(dest="ros2_command", metavar="TOOL")
    m = sub.add_parser(
        "mounts", help="the laser's and camera's mounts from the robot's /tf_static and /tf",
        description="Reads the robot's transforms (tf2_msgs/msg/TFMessage on /tf_static and /tf) from a "
                    "ROS 2 bag, or live from zenoh-bridge-ros2dds, and prints the mounts of the laser and "
                    "the camera on the base frame as the --set args of etc/ros2_robot.toml's lidar and "
                    "vision entries. A camera's optical frame (z forward) is turned to its body axes.")
    m.add_argument("--bag", type=Path, help="a ROS 2 bag folder with /tf_static (default: live over Zenoh)")
    m.add_argument("--port", type=port_number, default=7447, help="live: the deployment's hub port")
    m.add_argument("--wait", type=non_negative_number, default=3.0,
                   help="live: seconds to listen for transforms (default 3)")
    m.add_argument("--base", default="base_link", help="the robot's base frame (default base_link)")
    m.add_argument("--laser", default="", help="the laser's frame (e.g. base_scan, laser)")
    m.add_argument("--camera", default="",
                   help="the camera's frame (e.g. camera_link, or camera_color_optical_frame)")
    m.add_argument("--json", action="store_true", help="the mounts as one JSON object")
    m.set_defaults(handler=run)
    p.set_defaults(handler=lambda _args: (p.print_help(), 2)[1])


def run(args: argparse.Namespace) -> int:
    from mmr.bags import BagError
    from mmr.messages import MessageError
    from mmr.tf import (
        TransformError,
        camera_body,
        camera_setting,
        laser_setting,
        mount_of,
        tree_of,
        upside_down,
    )

    if not args.bag and args.wait <= 0:
        print("mmr ros2 mounts: --wait must be above 0 when listening live", file=sys.stderr)
        return 2

    try:
        heard = _from_bag(args.bag) if args.bag else _live(args.port, args.wait)
        tree = tree_of(msg for _, msg in heard)
        moving = _moving_joints(msg for key, msg in heard if key.rsplit("/", 1)[-1] == "tf")
    except (BagError, MessageError, TransformError) as err:
        print(f"mmr ros2 mounts: {err}", file=sys.stderr)
        return 2
    if not tree.frames:
        where = args.bag or f"the keys tf_static and tf on port {args.port} in {args.wait:g} s"
        print(f"mmr ros2 mounts: no transforms in {where}", file=sys.stderr)
        return 1
    if not (args.laser or args.camera):
        print(f"frames: {', '.join(tree.frames)}\ngive --laser FRAME and/or --camera FRAME")
        return 0
    out: dict[str, Any] = {}
    try:
        if args.laser:
            pose = tree.between(args.base, args.laser)
            if upside_down(pose):
                print(f"mmr ros2 mounts: {args.laser} is upside down on {args.base} (its z axis points "
                      "down): its scans are mirrored, which no mount setting expresses", file=sys.stderr)
                return 2
            mount = mount_of(pose)
            out["laser"] = {"frame": args.laser, "mount": mount, "set": laser_setting(mount),
                            "tilted": max(abs(mount.pitch), abs(mount.roll)) > math.radians(2.0)}
        if args.camera:
            pose, optical = camera_body(tree.between(args.base, args.camera), args.camera)
            mount = mount_of(pose)
            out["camera"] = {"frame": args.camera, "mount": mount, "set": camera_setting(mount),
                             "from_optical": optical}
        for name, frame in (("laser", args.laser), ("camera", args.camera)):
            if frame:  # a mount through a joint is only the joint's last pose
                out[name]["moving_joints"] = [j for j in tree.joints_between(args.base, frame) if j in moving]
    except TransformError as err:
        print(f"mmr ros2 mounts: {err}", file=sys.stderr)
        return 2
    if args.json:
        import msgspec

        print(json.dumps({k: {**v, "mount": msgspec.structs.asdict(v["mount"])} for k, v in out.items()}))
        return 0
    for name, entry in out.items():
        print(f"{name:6} {args.base} -> {entry['frame']}: --set '{entry['set']}'")
        if entry.get("tilted"):
            m = entry["mount"]
            tilt = f"pitch {math.degrees(m.pitch):.1f}, roll {math.degrees(m.roll):.1f} deg"
            print(f"       the laser is tilted ({tilt}): the leg detector takes its scans as level",
                  file=sys.stderr)
        if entry.get("from_optical"):
            print("       (turned from the optical frame to the camera body's axes)")
        if entry["moving_joints"]:
            hint = ("set mount.tf_key=\"tf\" in the ros2_rgbd entry: its pose is then looked up in /tf at "
                    "each frame" if name == "camera" else "the LIDAR takes a fixed mount")
            print(f"       the way passes joints that move ({', '.join(entry['moving_joints'])}, on /tf): "
                  f"this is their last pose; {hint}", file=sys.stderr)
    return 0


def _moving_joints(messages: Iterable[Any]) -> set[str]:
    """The child frames whose transforms on /tf change (a driver may send fixed ones there too)."""
    from mmr.tf import transforms_of

    seen: dict[str, set[tuple[float, ...]]] = {}
    for msg in messages:
        for _, child, translation, quaternion, _ in transforms_of(msg):
            seen.setdefault(child, set()).add(tuple(round(v, 4) for v in (*translation, *quaternion)))
    return {child for child, poses in seen.items() if len(poses) > 1}


def _from_bag(path: Path) -> list[tuple[str, Any]]:
    from mmr.bags import BagError, bridge_records, topics
    from mmr.ros2 import decode_cdr

    available = topics(path)
    present = [t for t in TF_TOPICS if t in available]
    if not present:
        raise BagError(f"bag {path}: no /tf_static or /tf (topics: {', '.join(sorted(available))})")
    _, records = bridge_records(path, present)
    return [(r.key, decode_cdr(r.payload, "tf2_msgs/msg/TFMessage")) for r in records]


def _live(port: int, wait: float) -> list[tuple[str, Any]]:
    """(key, TFMessage) heard on the bridge's keys for `wait` seconds (/tf_static fetched from the
    publishers' caches, as zenoh-bridge-ros2dds keeps a transient-local topic)."""
    from mmr.messages import MessageError
    from mmr.ros2 import decode_cdr
    from mmr.transport import Transport, TransportConfig

    payloads: list[tuple[str, bytes]] = []
    with Transport(TransportConfig(port=port), role="spoke") as tr:
        for key in ("tf_static", "tf"):  # /tf_static is latched: the bridge's cache holds it
            tr.subscriber(key, lambda s: payloads.append((str(s.key_expr), s.payload.to_bytes())),
                          history=key == "tf_static")
        time.sleep(wait)
    out = []
    for key, payload in payloads:
        try:
            out.append((key, decode_cdr(payload, "tf2_msgs/msg/TFMessage")))
        except MessageError as err:
            raise MessageError(f"a payload on {key} is no TFMessage: {err}") from err
    return out
