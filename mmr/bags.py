"""ROS 1 and ROS 2 bags through PyPI `rosbags` (no ROS install): opened with errors that name the file,
their topics, and a ROS 2 bag's messages as zenoh-bridge-ros2dds would publish them (the CDR payload on
the topic's key), so that recorded ROS 2 data runs through the ROS 2 adapters as a robot's would."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from mmr.experiment.recording import Record


class BagError(RuntimeError):
    """A bag that cannot be read as asked: missing, unreadable, or without the topic."""


def open_bag(path: Path) -> Any:
    """An open `rosbags.highlevel.AnyReader` of the bag at `path` (a ROS 1 .bag or a ROS 2 bag folder);
    the caller closes it."""
    from rosbags.highlevel import AnyReader

    if not path.exists():
        raise BagError(f"bag {path}: not found")
    try:
        reader = AnyReader([path])
        reader.open()
    except Exception as err:  # rosbags raises several types; name the file whatever it was
        raise BagError(f"bag {path}: cannot read ({err})") from err
    return reader


def topics(path: Path) -> dict[str, str]:
    """Topic -> message type of a bag."""
    reader = open_bag(Path(path))
    try:
        return {c.topic: c.msgtype for c in reader.connections}
    finally:
        reader.close()


def latched_topics(path: Path) -> dict[str, int]:
    """The topics of a ROS 2 bag that its publishers offered as transient local (latched: /tf_static),
    with their message counts: what the bridge keeps for subscribers that come later."""
    reader = open_bag(Path(path))
    try:
        out: dict[str, int] = {}
        for c in reader.connections:
            profiles = getattr(c.ext, "offered_qos_profiles", None) or []
            if c.topic.endswith("/tf_static") or any(
                    getattr(q.durability, "name", "") == "TRANSIENT_LOCAL" for q in profiles):
                out[c.topic] = out.get(c.topic, 0) + int(c.msgcount)
        return out
    finally:
        reader.close()


def bridge_key(topic: str, prefix: str = "") -> str:
    """The Zenoh key zenoh-bridge-ros2dds gives a ROS 2 topic: its name without the leading '/', after
    `prefix` when one is given."""
    key = topic.strip("/")
    return f"{prefix.strip('/')}/{key}" if prefix else key


def bridge_records(path: Path, wanted: Iterable[str] = (), prefix: str = "") -> tuple[dict[str, str],
                                                                                      Iterator[Record]]:
    """The topics of a ROS 2 bag (all, or `wanted`) as {topic: key}, and a stream of its messages in bag
    order as records of those keys, timed by the bag's record times, with their CDR payloads as stored:
    what the bridge publishes. The stream reads the bag as it goes (images need not fit in memory).

    Raises:
        BagError: the bag is missing or unreadable, is a ROS 1 bag (ROS 1 serialisation, not CDR:
            convert it first with `rosbags-convert --src BAG --dst FOLDER`), or lacks a wanted topic.
    """
    path = Path(path)
    reader = open_bag(path)
    try:
        if not reader.is2:
            raise BagError(f"bag {path}: a ROS 1 bag, whose messages are not CDR; convert it into a ROS 2 "
                           f"bag first: rosbags-convert --src {path} --dst {path.with_suffix('')}_ros2")
        by_topic = {c.topic: c for c in reader.connections}
        wanted = list(wanted) or sorted(by_topic)
        missing = [t for t in wanted if t not in by_topic]
        if missing:
            raise BagError(f"bag {path}: no topic {', '.join(missing)} "
                           f"(topics: {', '.join(sorted(by_topic))})")
        keys = {t: bridge_key(t, prefix) for t in wanted}
    except BaseException:
        reader.close()
        raise

    def stream() -> Iterator[Record]:
        try:
            messages = reader.messages(connections=[by_topic[t] for t in wanted])
            while True:
                try:
                    item = next(messages, None)
                except Exception as err:  # a damaged chunk: name the bag, stop there
                    raise BagError(f"bag {path}: damaged after the messages read so far ({err})") from err
                if item is None:
                    return
                conn, t_ns, raw = item
                yield Record(int(t_ns), keys[conn.topic], bytes(raw))
        finally:
            reader.close()

    return keys, stream()
