"""A pass-through component: decodes and validates each `DetectedObjects` and republishes it unchanged.

The runtime's smallest real component: the benchmark's baseline in place of the MPI, a test subject for
the base (counters, rejection, restart), and a bridge between key spaces. Run it as
`python -m mmr.relay etc/relay.toml`.
"""

from __future__ import annotations

import math

import msgspec

from mmr.component import Component, Rejected
from mmr.config import ComponentConfig, KeyExpr
from mmr.messages import DetectedObjects


class RelaySection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """`[relay]`: what is relayed where."""

    input: KeyExpr = "objects/*"
    """Key expression subscribed to, relative to `<robot>/` (wildcards allowed)."""
    output: KeyExpr = "relay/objects"
    """Key published on, relative to `<robot>/`."""
    check_values: bool = True
    """Reject objects with non-finite numbers or confidences outside [0, 1] (reason names the field)."""


class RelayConfig(ComponentConfig):
    relay: RelaySection = msgspec.field(default_factory=RelaySection)


def check_object_values(msg: DetectedObjects) -> None:
    """Raises `Rejected("invalid <field>")` for the first object value that is NaN/inf or out of range."""
    for obj in msg.objects:
        for name in ("c_id", "c_type"):
            c = getattr(obj, name)
            if not 0.0 <= c <= 1.0:  # also catches NaN
                raise Rejected(f"invalid {name}", f"object {obj.id!r}: {name} {c} is not in [0, 1]")
        for name in ("pose", "pose_err", "t"):
            values = getattr(obj, name)
            if not all(math.isfinite(v) for v in (values if isinstance(values, tuple) else (values,))):
                raise Rejected(f"invalid {name}", f"object {obj.id!r}: {name} {values} is not finite")


class Relay(Component[RelayConfig]):
    """Pass-through component: republishes every valid DetectedObjects message."""

    config_type = RelayConfig

    def setup(self) -> None:
        cfg = self.config.relay
        self.out = self.publisher(self.key(cfg.output), check_objects=False)  # others' objects, as they came
        self.subscribe(self.key(cfg.input), DetectedObjects, self.on_objects)

    def on_objects(self, msg: DetectedObjects, key: str) -> None:
        if self.config.relay.check_values:
            check_object_values(msg)
        self.count("objects", len(msg.objects))
        self.out.put(msg)


if __name__ == "__main__":
    raise SystemExit(Relay.main())
