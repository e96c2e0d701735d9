"""Subcommands of `mmr`: one module per subcommand, each with `register(subparsers)`.

`mmr.cli` discovers the modules of this package, so adding a subcommand is adding a module here; its
heavy imports belong inside the handler so that `mmr --help` stays fast.
"""

from __future__ import annotations

import argparse
import math

from mmr.keys import key_problem, segment_problem


def port_number(text: str) -> int:
    """The argparse type of every `--port` option: a TCP port, 1..65535, refused before anything runs
    (a Struct built from it directly, as `TransportConfig(port=...)`, is not checked)."""
    return _port(text, lowest=1)


def port_number_or_any(text: str) -> int:
    """The argparse type of a port to bind, where 0 asks the system for any free one."""
    return _port(text, lowest=0)


def _port(text: str, *, lowest: int) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not lowest <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port} is not a port number ({lowest}..65535)")
    return port


def count_number(text: str) -> int:
    """The argparse type of a count: 0, 1, 2, ... (a negative one once stopped an echo after one message)."""
    try:
        n = int(text)
    except ValueError:
        n = -1
    if n < 0:
        raise argparse.ArgumentTypeError(f"{text!r} is not a count (0, 1, 2, ...)")
    return n


def non_negative_number(text: str) -> float:
    """The argparse type of durations, speeds and waits: a finite number >= 0 (`nan` and `inf` once
    passed, and made a loop end at once or never)."""
    return _number(text, lowest=0.0, strict=False)


def positive_number(text: str) -> float:
    """The argparse type of periods, gates and scales: a finite number > 0."""
    return _number(text, lowest=0.0, strict=True)


def _number(text: str, *, lowest: float, strict: bool) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(x) or x < lowest or (strict and x == lowest):
        bound = f"{'>' if strict else '>='} {lowest:g}"
        raise argparse.ArgumentTypeError(f"{text} is not a finite number {bound}")
    return x


def key_expression(text: str) -> str:
    """The argparse type of a key expression argument (Zenoh would refuse a bad one with a traceback)."""
    problem = key_problem(text)
    if problem:
        raise argparse.ArgumentTypeError(f"not a key expression: {problem}")
    return text


def key_segment(text: str) -> str:
    """The argparse type of a name that becomes one chunk of a key (a robot, a graph)."""
    problem = segment_problem(text)
    if problem:
        raise argparse.ArgumentTypeError(problem)
    return text
