"""The replication wire format: fine-grained deltas (one register each) and anti-entropy digests.

Every change travels as the new state of one register, stamped `(t, a)` (time in ns from the writer's
hybrid logical clock, writer's agent id):

- `NodeOp`: a node's existence, name and type; `alive=False` is a tombstone (ids are never reused, so a
  tombstone is final and later deltas for that id are dropped).
- `NodeAttrOp`: one attribute of one node (`present=False` removes it).
- `EdgeOp`: one edge (src, dst, type); `alive=False` deletes it (an edge may be inserted again later).
- `EdgeAttrOp`: one attribute of one edge.

A `DeltaBatch` carries many ops from one sender; a `Digest` carries the sender's per-bucket register
hashes, which peers compare with theirs to repair what loss or a partition made them miss; an `Ack`
what the persisting agent has committed. All are MessagePack (msgspec) with a schema version.
"""

from __future__ import annotations

import gc
from typing import Any, Union

import msgspec

DSR_SCHEMA_VERSION = 1


class NodeOp(msgspec.Struct, array_like=True, gc=False, tag_field="op", tag=0):
    id: int
    t: int
    a: int
    alive: bool
    name: str
    type: str
    creator: int


class NodeAttrOp(msgspec.Struct, array_like=True, gc=False, tag_field="op", tag=1):
    id: int
    name: str
    t: int
    a: int
    code: int
    value: Any
    present: bool = True


class EdgeOp(msgspec.Struct, array_like=True, gc=False, tag_field="op", tag=2):
    src: int
    dst: int
    type: str
    t: int
    a: int
    alive: bool


class EdgeAttrOp(msgspec.Struct, array_like=True, gc=False, tag_field="op", tag=3):
    src: int
    dst: int
    type: str
    name: str
    t: int
    a: int
    code: int
    value: Any
    present: bool = True


Op = Union[NodeOp, NodeAttrOp, EdgeOp, EdgeAttrOp]  # noqa: UP007 (msgspec needs a runtime union)


class DeltaBatch(msgspec.Struct, tag="dsr_delta", kw_only=True):
    v: int = DSR_SCHEMA_VERSION
    graph: str
    sender: int
    ops: list[Op]
    snapshot: bool = False  # a whole-graph answer to a join


class Digest(msgspec.Struct, tag="dsr_digest", kw_only=True):
    v: int = DSR_SCHEMA_VERSION
    graph: str
    sender: int
    buckets: list[int]  # XOR of the 64-bit hashes of each bucket's registers
    registers: int  # how many registers the sender holds
    instance: int = 0  # random per participant: two with one agent id tell each other apart by it


class Ack(msgspec.Struct, tag="dsr_ack", kw_only=True):
    """Published by the agent that persists the graph once changes are committed to its store."""

    v: int = DSR_SCHEMA_VERSION
    graph: str
    sender: int
    committed: int  # registers committed so far in this run
    marks: dict[str, int] = {}  # application marks made durable (e.g. {"mpi_iteration": 41})


Message = Union[DeltaBatch, Digest, Ack]  # noqa: UP007

_enc = msgspec.msgpack.Encoder()
_dec = msgspec.msgpack.Decoder(Message)
_dec_ops = msgspec.msgpack.Decoder(Op)


class DeltaError(ValueError):
    """A replication message that cannot be decoded, or of an unknown schema version."""


def encode(msg: DeltaBatch | Digest | Ack) -> bytes:
    return _enc.encode(msg)


def encode_op(op: Op) -> bytes:
    return _enc.encode(op)


def decode_op(payload: bytes) -> Op:
    return _dec_ops.decode(payload)


def decode(payload: bytes | bytearray | memoryview) -> DeltaBatch | Digest | Ack:
    pause = len(payload) > 100_000 and gc.isenabled()  # see Graph.apply
    if pause:
        gc.disable()
    try:
        msg = _dec.decode(payload)
    except msgspec.DecodeError as err:
        raise DeltaError(f"DSR message: {err}") from err
    finally:
        if pause:
            gc.enable()
    if msg.v != DSR_SCHEMA_VERSION:
        raise DeltaError(f"DSR message: unknown schema version {msg.v} (this build reads "
                         f"{DSR_SCHEMA_VERSION})")
    return msg
