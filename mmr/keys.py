"""The shape of Zenoh key expressions, checked where they enter: in configs (`mmr.config.KeyExpr`) and on
the command line (`mmr.commands.key_expression`). Zenoh refuses anything else only at its first use,
which in a component is its start: a restart loop instead of an error naming the key. No transport
import here, so the CLI stays fast to start."""

from __future__ import annotations

import re

KEY_EXPR = r"^[^/#?]+(?:/[^/#?]+)*$"
"""`/`-separated chunks, none empty (no leading, trailing or double `/`), none of `#` and `?`; the
wildcards `*` and `**` are chunks like others."""

SEGMENT = r"^[A-Za-z0-9_\-]+$"
"""One chunk of a key that this project builds from a name (a robot, a generator, a sensor)."""

_KEY = re.compile(KEY_EXPR)
_SEGMENT = re.compile(SEGMENT)


def key_problem(text: str) -> str:
    """What is wrong with `text` as a key expression ("" when nothing)."""
    if _KEY.fullmatch(text):
        return ""
    if not text:
        return "an empty key"
    if text.startswith("/") or text.endswith("/") or "//" in text:
        hint = f": the ROS topic {text} is the key {text.strip('/')}" if text.startswith("/") else ""
        return f"{text!r} has an empty chunk (no leading, trailing or double '/'){hint}"
    return f"{text!r} has '#' or '?', which key expressions cannot hold"


def segment_problem(text: str) -> str:
    """What is wrong with `text` as a name that becomes one chunk of a key ("" when nothing)."""
    return "" if _SEGMENT.fullmatch(text) else f"{text!r} must be letters, digits, '_' or '-' (a key segment)"
