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
    """A graph holding what a graph-store agent's store has, read without writing to it: a store whose
    agent has stopped is opened immutable (no -wal or -shm files appear beside it); one whose agent runs
    (its -wal is there), or starts during the read (the file changed meanwhile), read-only, which lets
    the agent go on.

    Raises:
        StoreError: the file cannot be read, is another application's database, or a register is invalid.
    """
    p = Path(path)
    wal = p.with_name(p.name + "-wal")
    if not wal.exists():
        try:
            before = p.stat()
            graph = _read(p, "immutable=1", agent_id)
            after = p.stat()
            unchanged = (before.st_mtime_ns, before.st_size) == (after.st_mtime_ns, after.st_size)
            if unchanged and not wal.exists():
                return graph
        except (StoreError, OSError):  # torn by a writer that started: read again, with its locks
            pass
    return _read(p, "mode=ro", agent_id)


def _read(path: Path, mode: str, agent_id: int) -> Graph:
    try:
        db = sqlite3.connect(f"{path.resolve().as_uri()}?{mode}", uri=True)
    except sqlite3.Error as err:
        raise StoreError(f"store {path}: {err}") from None
    try:
        _check_tables(db, path, exact=True)
        graph = Graph(agent_id)
        _restore(db, path, graph)
    finally:
        db.close()
    return graph


def _check_tables(db: sqlite3.Connection, path: Path, *, exact: bool) -> None:
    """A store's database has the store's tables (`exact`), or no others (a new store is made in it)."""
    try:
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
                  if not r[0].startswith("sqlite_")}
    except sqlite3.Error as err:
        raise StoreError(f"store {path}: {err}") from None
    if (tables != {"regs", "meta"}) if exact else bool(tables - {"regs", "meta"}):
        raise StoreError(f"store {path}: another application's database (tables {sorted(tables)}), not a "
                         "graph store; give another path")


def _restore(db: sqlite3.Connection, path: Path, graph: Graph) -> int:
    """Applies every stored register to `graph`; returns how many."""
    try:
        ops: list[Op] = [decode_op(r[0]) for r in db.execute("SELECT op FROM regs").fetchall()]
    except (sqlite3.Error, msgspec.DecodeError, TypeError) as err:  # TypeError: a row that is no BLOB
        raise StoreError(f"store {path}: cannot restore: {err}") from None
    for r in graph.apply(ops):
        raise StoreError(f"store {path}: a stored register is invalid: {r.reason}")
    return len(ops)


class Store:
    def __init__(self, path: str | Path, synchronous: str = "NORMAL") -> None:
        if synchronous.upper() not in ("OFF", "NORMAL", "FULL", "EXTRA"):
            raise StoreError(f"store: synchronous={synchronous!r} is not one of OFF, NORMAL, FULL, EXTRA")
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(str(self.path), isolation_level=None, check_same_thread=False)
            try:  # a typo in [dsr] store must not take over another file
                _check_tables(self._db, self.path, exact=False)
            except StoreError:
                self._db.close()
                raise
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
        return _restore(self._db, self.path, graph)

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
