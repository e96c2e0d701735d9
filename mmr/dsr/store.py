"""SQLite (WAL) persistence of a graph replica: one row per register, written in batched transactions.

The store mirrors the replica's registers (see `graph.py`): it observes every register the graph sets
or drops and keeps the latest op per register in memory until `commit()`, which writes them in one
transaction (so 1,000 events/s cost a few transactions per second, not thousands). A change is durable,
and may be acknowledged, once the `commit()` that includes it has returned. `restore()` re-applies every
stored op to an empty replica on start-up. `synchronous=NORMAL` in WAL mode survives a killed process
(the case this guards against); `FULL` also survives power loss, at a cost per commit.
Application marks (e.g. the last MPI iteration fully written) are committed in the same transaction.
"""

from __future__ import annotations

import sqlite3
import threading
from pathlib import Path
from typing import Any

import msgspec

from mmr.dsr.graph import Graph
from mmr.dsr.ops import Op, decode_op, encode_op

_SCHEMA = """
CREATE TABLE IF NOT EXISTS regs (key TEXT PRIMARY KEY, op BLOB NOT NULL) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS meta (name TEXT PRIMARY KEY, value INTEGER NOT NULL);
"""


class StoreError(RuntimeError):
    """The store cannot be opened or written (path, permissions, corrupt file)."""


SQLITE_MAGIC = b"SQLite format 3\x00"


def is_store(path: str | Path) -> bool:
    """Whether a file is an SQLite database (a graph store, or another application's)."""
    try:
        with Path(path).open("rb") as f:
            return f.read(len(SQLITE_MAGIC)) == SQLITE_MAGIC
    except OSError:
        return False


def read_store(path: str | Path, agent_id: int = 0) -> Graph:
    """A graph holding what a graph-store agent's store has, read without writing to it (the agent may
    be running: SQLite's WAL lets it go on).

    Raises:
        StoreError: the file cannot be read, is another application's database, or a register is invalid.
    """
    p = Path(path)
    try:
        db = sqlite3.connect(f"{p.resolve().as_uri()}?mode=ro", uri=True)
    except sqlite3.Error as err:
        raise StoreError(f"store {p}: {err}") from None
    try:
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
                  if not r[0].startswith("sqlite_")}
        if tables != {"regs", "meta"}:
            raise StoreError(f"store {p}: another application's database (tables {sorted(tables)}), not a "
                             "graph store")
        ops: list[Op] = [decode_op(r[0]) for r in db.execute("SELECT op FROM regs")]
    except (sqlite3.Error, msgspec.DecodeError, TypeError) as err:
        raise StoreError(f"store {p}: cannot read: {err}") from None
    finally:
        db.close()
    graph = Graph(agent_id)
    for r in graph.apply(ops):
        raise StoreError(f"store {p}: a stored register is invalid: {r.reason}")
    return graph


class Store:
    def __init__(self, path: str | Path, synchronous: str = "NORMAL") -> None:
        if synchronous.upper() not in ("OFF", "NORMAL", "FULL", "EXTRA"):
            raise StoreError(f"store: synchronous={synchronous!r} is not one of OFF, NORMAL, FULL, EXTRA")
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(str(self.path), isolation_level=None, check_same_thread=False)
            tables = {r[0] for r in self._db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
                      if not r[0].startswith("sqlite_")}
            if tables - {"regs", "meta"}:  # a typo in [dsr] store must not take over another file
                self._db.close()
                raise StoreError(f"store {self.path}: another application's database (tables "
                                 f"{sorted(tables)}), not a graph store; give another path")
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute(f"PRAGMA synchronous={synchronous.upper()}")
            self._db.executescript(_SCHEMA)
        except sqlite3.Error as err:
            raise StoreError(f"store {self.path}: {err}") from None
        self._dirty: dict[str, bytes | None] = {}
        self._lock = threading.Lock()
        self._commit_lock = threading.Lock()
        self.committed = 0
        self.commits = 0

    def restore(self, graph: Graph) -> int:
        """Applies every stored register to `graph` (before attaching); returns how many."""
        try:
            rows = self._db.execute("SELECT op FROM regs").fetchall()
            ops: list[Op] = [decode_op(r[0]) for r in rows]
        except (sqlite3.Error, msgspec.DecodeError, TypeError) as err:  # TypeError: a row that is no BLOB
            raise StoreError(f"store {self.path}: cannot restore: {err}") from None
        for r in graph.apply(ops):
            raise StoreError(f"store {self.path}: a stored register is invalid: {r.reason}")
        return len(ops)

    def marks(self) -> dict[str, int]:
        return dict(self._db.execute("SELECT name, value FROM meta").fetchall())

    def attach(self, graph: Graph) -> None:
        graph.observers.append(self._observe)

    def _observe(self, key: tuple[Any, ...], op: Op | None) -> None:
        k = repr(key)
        data = None if op is None else encode_op(op)
        with self._lock:
            self._dirty[k] = data

    @property
    def dirty(self) -> int:
        return len(self._dirty)

    def commit(self, marks: dict[str, int] | None = None) -> int:
        """Writes every change observed so far in one transaction; returns the registers written."""
        with self._commit_lock:
            with self._lock:
                dirty, self._dirty = self._dirty, {}
            if not dirty and not marks:
                return 0
            upserts = [(k, v) for k, v in dirty.items() if v is not None]
            deletes = [(k,) for k, v in dirty.items() if v is None]
            try:
                self._db.execute("BEGIN")
                self._db.executemany("INSERT OR REPLACE INTO regs (key, op) VALUES (?, ?)", upserts)
                self._db.executemany("DELETE FROM regs WHERE key = ?", deletes)
                if marks:
                    self._db.executemany("INSERT OR REPLACE INTO meta (name, value) VALUES (?, ?)",
                                         list(marks.items()))
                self._db.execute("COMMIT")
            except sqlite3.Error as err:
                self._db.execute("ROLLBACK")
                with self._lock:  # keep them for the next try, unless newer changes replaced them
                    for k, v in dirty.items():
                        self._dirty.setdefault(k, v)
                raise StoreError(f"store {self.path}: commit failed: {err}") from None
            self.committed += len(dirty)
            self.commits += 1
            return len(dirty)

    def close(self) -> None:
        self._db.close()
