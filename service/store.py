"""The service's durable store: one SQLite file in the data folder.

Every accepted map, plan, flight and replay is a row, committed before the API answers, so a
killed server loses nothing it has acknowledged. Only the API process writes (workers report
through their futures), so there is one writer and many readers:

- ``journal_mode=WAL``: readers never wait for the writer, so ``GET /plans/{id}`` stays cheap
  while progress is being written.
- ``synchronous``: in WAL mode ``NORMAL`` already survives a killed process (a commit is in the
  WAL in the OS cache before ``commit()`` returns); ``FULL`` (the default here) also fsyncs the
  WAL on each commit so an acknowledged job survives a power cut. Progress updates, which are
  worthless after a crash, are written with ``durable=False`` (``NORMAL``) to skip the fsync.

Connections are per thread (sqlite3 objects must not be shared across threads unguarded);
writes are serialised by a lock so ``BEGIN IMMEDIATE`` never has to wait on ourselves.
"""
from __future__ import annotations

import json
import logging
import sqlite3
import threading
import time
import uuid
from collections.abc import Callable, Iterable
from enum import Enum
from pathlib import Path
from typing import Any, overload

from service.diskspace import DiskFull, is_disk_full

log = logging.getLogger("corridor.store")

SCHEMA = """
CREATE TABLE IF NOT EXISTS maps (
  id TEXT PRIMARY KEY, name TEXT NOT NULL, kind TEXT NOT NULL, path TEXT NOT NULL,
  summary TEXT NOT NULL, scene TEXT, octree TEXT, created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS plans (
  id TEXT PRIMARY KEY, map_id TEXT NOT NULL, status TEXT NOT NULL, request TEXT NOT NULL,
  progress REAL NOT NULL DEFAULT 0, best_cost REAL, error TEXT, result TEXT,
  cancel_requested INTEGER NOT NULL DEFAULT 0, attempts INTEGER NOT NULL DEFAULT 0,
  created REAL NOT NULL, started REAL, finished REAL, updated REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS plans_status ON plans(status);
CREATE TABLE IF NOT EXISTS flights (
  id TEXT PRIMARY KEY, plan_id TEXT NOT NULL, vehicle TEXT NOT NULL, status TEXT NOT NULL,
  request TEXT NOT NULL, progress TEXT, error TEXT, report TEXT, out_dir TEXT,
  created REAL NOT NULL, started REAL, finished REAL, updated REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS flights_status ON flights(status);
CREATE TABLE IF NOT EXISTS replays (
  id TEXT PRIMARY KEY, plan_id TEXT NOT NULL, report TEXT NOT NULL, out_dir TEXT, created REAL NOT NULL
);
"""

JSON_COLUMNS = {"summary", "scene", "octree", "request", "result", "progress", "report", "workers"}


class Status(str, Enum):  # noqa: UP042 (StrEnum would change str() of a status)
    """A plan's or flight's state: queued -> running -> done | failed | cancelled."""

    queued = "queued"
    running = "running"
    done = "done"
    failed = "failed"
    cancelled = "cancelled"


ACTIVE = (Status.queued.value, Status.running.value)
TERMINAL = (Status.done.value, Status.failed.value, Status.cancelled.value)


class QueueFull(Exception):
    """The queue holds ``max_queued_jobs`` plans already."""


class StoreFull(DiskFull):
    """A write failed because the data folder's disk is full, even after the reserve was freed."""


def new_id(prefix: str) -> str:
    return f"{prefix}-{uuid.uuid4().hex[:12]}"


@overload
def _row(r: sqlite3.Row) -> dict[str, Any]: ...
@overload
def _row(r: None) -> None: ...
@overload
def _row(r: sqlite3.Row | None) -> dict[str, Any] | None: ...
def _row(r: sqlite3.Row | None) -> dict[str, Any] | None:  # a row is a dict, a missing row None
    if r is None:
        return None
    d = dict(r)
    for k in JSON_COLUMNS & d.keys():
        if isinstance(d[k], str):
            d[k] = json.loads(d[k])
    return d


def _filters(**kw: Any) -> tuple[str, list[Any]]:
    """``WHERE`` clause and parameters for the given column filters (None: no filter; a list
    or tuple: IN)."""
    conds: list[str] = []
    params: list[Any] = []
    for col, v in kw.items():
        if v is None or (isinstance(v, (list, tuple, set)) and not v):
            continue
        if isinstance(v, (list, tuple, set)):
            v = [x.value if isinstance(x, Enum) else x for x in v]
            conds.append(f"{col} IN ({','.join('?' * len(v))})")
            params += list(v)
        else:
            conds.append(f"{col} = ?")
            params.append(v.value if isinstance(v, Enum) else v)
    return ("WHERE " + " AND ".join(conds)) if conds else "", params


def _rollback(c: sqlite3.Connection) -> None:
    """Undo a failed transaction, if SQLite has not already: a COMMIT that fails for want of
    space rolls back by itself, and a second ROLLBACK ("cannot rollback - no transaction is
    active") would hide the real error."""
    if not c.in_transaction:
        return
    try:
        c.execute("ROLLBACK")
    except sqlite3.Error as exc:
        log.error("ROLLBACK after a failed write failed too: %s", exc)


def _enc(v: Any) -> Any:
    return json.dumps(v, allow_nan=False) if isinstance(v, (dict, list)) else v


class Store:
    def __init__(self, path: str | Path, synchronous: str = "FULL", on_full: Callable[[], None] | None = None) -> None:
        self.path = Path(path)
        self.on_full = on_full  # frees space (the disk reserve) before a write that failed for want of it is retried
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.synchronous = synchronous
        self._local = threading.local()
        self._write_lock = threading.Lock()
        with self._write_lock:
            c = self._conn()
            c.executescript(SCHEMA)
            cols = {r[1] for r in c.execute("PRAGMA table_info(plans)").fetchall()}
            if "workers" not in cols:  # added later: the worker processes that ran the plan's legs
                c.execute("ALTER TABLE plans ADD COLUMN workers TEXT")
            fcols = {r[1] for r in c.execute("PRAGMA table_info(flights)").fetchall()}
            if "stop_requested" not in fcols:  # added later: DELETE /flights/{id} on a running flight
                c.execute("ALTER TABLE flights ADD COLUMN stop_requested INTEGER NOT NULL DEFAULT 0")

    # -- connections ----------------------------------------------------------------------
    def _conn(self) -> sqlite3.Connection:
        c = getattr(self._local, "conn", None)
        if c is None:
            c = sqlite3.connect(self.path, timeout=30, isolation_level=None, check_same_thread=True)
            c.row_factory = sqlite3.Row
            c.execute("PRAGMA journal_mode=WAL")
            c.execute("PRAGMA busy_timeout=30000")
            c.execute(f"PRAGMA synchronous={self.synchronous}")
            self._local.conn = c
            self._local.sync = self.synchronous
        return c

    def _write(self, sql: str, params: Iterable[Any] = (), durable: bool = True) -> int:
        """One statement in its own transaction. On a full disk the space reserve is freed
        (``on_full``) and the write tried once more; if it still fails: StoreFull."""
        params = tuple(params)
        try:
            return self._write_once(sql, params, durable)
        except sqlite3.OperationalError as exc:
            if not is_disk_full(exc):
                raise
            if self.on_full is None:
                raise StoreFull(f"the store could not write: {exc}") from exc
        self.on_full()
        try:
            return self._write_once(sql, params, durable)
        except sqlite3.OperationalError as exc:
            if is_disk_full(exc):
                raise StoreFull(f"the store could not write: the data folder's disk is full ({exc})") from exc
            raise

    def _write_once(self, sql: str, params: tuple[Any, ...], durable: bool) -> int:
        with self._write_lock:
            c = self._conn()
            want = self.synchronous if durable else "NORMAL"
            if self._local.sync != want:
                c.execute(f"PRAGMA synchronous={want}")
                self._local.sync = want
            c.execute("BEGIN IMMEDIATE")
            try:
                n = c.execute(sql, params).rowcount
                c.execute("COMMIT")
            except BaseException:
                _rollback(c)  # the statement's or COMMIT's own error is what the caller sees
                raise
            return n

    def _one(self, sql: str, params: Iterable[Any] = ()) -> dict[str, Any] | None:
        row: sqlite3.Row | None = self._conn().execute(sql, tuple(params)).fetchone()
        return _row(row)

    def _all(self, sql: str, params: Iterable[Any] = ()) -> list[dict[str, Any]]:
        return [_row(r) for r in self._conn().execute(sql, tuple(params)).fetchall()]

    def _insert(self, table: str, fields: dict[str, Any], durable: bool = True) -> None:
        cols = ", ".join(fields)
        qs = ", ".join("?" for _ in fields)
        self._write(f"INSERT INTO {table} ({cols}) VALUES ({qs})", [_enc(v) for v in fields.values()], durable)

    def _update(self, table: str, id_: str, fields: dict[str, Any], durable: bool = True, where: str = "") -> int:
        if table in ("plans", "flights"):
            fields = {**fields, "updated": time.time()}
        sets = ", ".join(f"{k} = ?" for k in fields)
        return self._write(f"UPDATE {table} SET {sets} WHERE id = ? {where}",
                           [_enc(v) for v in fields.values()] + [id_], durable)

    # -- maps -----------------------------------------------------------------------------
    def add_map(self, id_: str, name: str, kind: str, path: str, summary: dict[str, Any],
                scene: dict[str, Any] | None = None, octree: dict[str, Any] | None = None,
                replace: bool = False) -> None:
        if replace:
            self._write("DELETE FROM maps WHERE id = ?", (id_,))
        self._insert("maps", {"id": id_, "name": name, "kind": kind, "path": path, "summary": summary, "scene": scene,
                                  "octree": octree, "created": time.time()})

    def get_map(self, id_: str) -> dict[str, Any] | None:
        return self._one("SELECT * FROM maps WHERE id = ?", (id_,))

    def list_maps(self) -> list[dict[str, Any]]:
        return self._all("SELECT * FROM maps ORDER BY created, id")

    def set_map_octree(self, id_: str, octree: dict[str, Any]) -> None:
        self._update("maps", id_, {"octree": octree})

    # -- plans ----------------------------------------------------------------------------
    def add_plan(self, id_: str, map_id: str, request: dict[str, Any], max_queued: int | None = None) -> dict[str, Any]:
        """Insert a queued plan; with ``max_queued``, only if fewer plans are queued (the count
        and the insert in one ``BEGIN IMMEDIATE`` transaction, so concurrent requests cannot
        all see room). Raises QueueFull."""
        now = time.time()
        fields = {"id": id_, "map_id": map_id, "status": "queued", "request": request, "created": now, "updated": now}
        cols, qs = ", ".join(fields), ", ".join("?" for _ in fields)
        params = [_enc(v) for v in fields.values()]
        if max_queued is None:
            self._write(f"INSERT INTO plans ({cols}) VALUES ({qs})", params)
        else:
            n = self._write(f"INSERT INTO plans ({cols}) SELECT {qs} WHERE "
                            "(SELECT COUNT(*) FROM plans WHERE status = 'queued') < ?", params + [int(max_queued)])
            if n == 0:
                raise QueueFull(max_queued)
        return self.get_plan(id_)  # type: ignore[return-value]  # the row inserted just above

    def get_plan(self, id_: str) -> dict[str, Any] | None:
        return self._one("SELECT * FROM plans WHERE id = ?", (id_,))

    def get_plan_status(self, id_: str) -> dict[str, Any] | None:
        """The small columns only: what a poller needs, without the result document."""
        return self._one("SELECT id, map_id, status, progress, best_cost, error, cancel_requested, attempts, "
                         "created, started, finished, updated FROM plans WHERE id = ?", (id_,))

    def list_plans(self, status: Iterable[str] | None = None, limit: int = 100, offset: int = 0,
                   map_id: str | None = None, oldest_first: bool | None = None) -> list[dict[str, Any]]:
        """Plans without their documents; newest first unless filtered by status only (the
        recovery order: oldest first)."""
        cols = "id, map_id, status, progress, best_cost, error, created, started, finished, updated"
        where, params = _filters(status=status, map_id=map_id)
        asc = oldest_first if oldest_first is not None else bool(status) and map_id is None
        return self._all(f"SELECT {cols} FROM plans {where} ORDER BY created {'ASC' if asc else 'DESC'}, id "
                         "LIMIT ? OFFSET ?", params + [limit, offset])

    def update_plan(self, id_: str, durable: bool = True, only_if_active: bool = False, **fields: Any) -> int:
        where = "AND status IN ('queued', 'running')" if only_if_active else ""
        return self._update("plans", id_, fields, durable, where)

    def request_cancel(self, id_: str) -> int:
        """Cancel a queued plan at once; flag a running one for its worker. Returns rows changed."""
        now = time.time()
        n = self._write("UPDATE plans SET status = 'cancelled', cancel_requested = 1, finished = ?, updated = ?, "
                        "error = 'cancelled by request' WHERE id = ? AND status = 'queued'", (now, now, id_))
        n += self._write("UPDATE plans SET cancel_requested = 1, updated = ? WHERE id = ? AND status = 'running'",
                         (now, id_))
        return n

    def count_plans(self, status: str) -> int:
        return int(self._conn().execute("SELECT COUNT(*) FROM plans WHERE status = ?", (status,)).fetchone()[0])

    # -- flights --------------------------------------------------------------------------
    def add_flight(self, id_: str, plan_id: str, vehicle: str, request: dict[str, Any]) -> dict[str, Any]:
        now = time.time()
        self._insert("flights", {"id": id_, "plan_id": plan_id, "vehicle": vehicle, "status": "queued", "request": request,
                                     "created": now, "updated": now})
        return self.get_flight(id_)  # type: ignore[return-value]  # the row inserted just above

    def get_flight(self, id_: str) -> dict[str, Any] | None:
        return self._one("SELECT * FROM flights WHERE id = ?", (id_,))

    def list_flights(self, status: Iterable[str] | None = None, limit: int = 100, offset: int = 0,
                     plan_id: str | None = None, vehicle: str | None = None,
                     oldest_first: bool | None = None) -> list[dict[str, Any]]:
        where, params = _filters(status=status, plan_id=plan_id, vehicle=vehicle)
        asc = oldest_first if oldest_first is not None else bool(status) and not (plan_id or vehicle)
        return self._all(f"SELECT * FROM flights {where} ORDER BY created {'ASC' if asc else 'DESC'}, id "
                         "LIMIT ? OFFSET ?", params + [limit, offset])

    def cancel_queued_flight(self, id_: str) -> int:
        now = time.time()
        return self._write("UPDATE flights SET status = 'cancelled', stop_requested = 1, finished = ?, updated = ?, "
                           "error = 'cancelled by request before take-off' WHERE id = ? AND status = 'queued'",
                           (now, now, id_))

    def update_flight(self, id_: str, durable: bool = True, **fields: Any) -> int:
        return self._update("flights", id_, fields, durable)

    def count_flights(self, status: str) -> int:
        return int(self._conn().execute("SELECT COUNT(*) FROM flights WHERE status = ?", (status,)).fetchone()[0])

    # -- replays --------------------------------------------------------------------------
    def list_replays(self, limit: int = 100, offset: int = 0, plan_id: str | None = None) -> list[dict[str, Any]]:
        where, params = _filters(plan_id=plan_id)
        return self._all(f"SELECT id, plan_id, out_dir, created FROM replays {where} ORDER BY created DESC, id "
                         "LIMIT ? OFFSET ?", params + [limit, offset])

    def add_replay(self, id_: str, plan_id: str, report: dict[str, Any], out_dir: str | None) -> None:
        self._insert("replays", {"id": id_, "plan_id": plan_id, "report": report, "out_dir": out_dir, "created": time.time()})

    def get_replay(self, id_: str) -> dict[str, Any] | None:
        return self._one("SELECT * FROM replays WHERE id = ?", (id_,))

    # -- deletion and retention -----------------------------------------------------------
    deletions = 0  # bumped by every delete: caches of finished documents drop what they hold

    def delete(self, table: str, id_: str) -> int:
        assert table in ("maps", "plans", "flights", "replays")
        n = self._write(f"DELETE FROM {table} WHERE id = ?", (id_,))
        self.deletions += 1
        return n

    def count_refs(self, table: str, column: str, id_: str, active_only: bool = False) -> int:
        assert (table, column) in (("plans", "map_id"), ("flights", "plan_id"))
        extra = " AND status IN ('queued', 'running')" if active_only else ""
        return int(self._conn().execute(f"SELECT COUNT(*) FROM {table} WHERE {column} = ?{extra}",
                                        (id_,)).fetchone()[0])

    def expired(self, before: float) -> dict[str, list[dict[str, Any]]]:
        """Finished plans, flights and replays that finished before ``before`` (retention). The
        age counts from the end of the job, not its creation: a plan that queued or ran longer
        than the retention period is not deleted the moment it finishes."""
        return {"plans": self._all("SELECT id FROM plans WHERE status IN ('done', 'failed', 'cancelled') AND "
                                   "COALESCE(finished, created) < ?", (before,)),
                "flights": self._all("SELECT id, out_dir FROM flights WHERE status IN ('done', 'failed', "
                                     "'cancelled') AND COALESCE(finished, created) < ?", (before,)),
                "replays": self._all("SELECT id, out_dir FROM replays WHERE created < ?", (before,))}

    # -- recovery -------------------------------------------------------------------------
    def recover(self) -> tuple[list[str], list[str]]:
        """After a restart: plans that were queued or running go back to the queue (in the
        order they were accepted); flights that were running are failed ``interrupted``.
        Returns (requeued plan ids, interrupted flight ids)."""
        now = time.time()
        # a cancel that was asked for is honoured, even if the server died before the worker
        # stopped: those plans end cancelled, not back in the queue
        self._write("UPDATE plans SET status = 'cancelled', finished = ?, updated = ?, error = 'cancelled by request' "
                    "WHERE status IN ('queued', 'running') AND cancel_requested = 1", (now, now))
        plans = [p["id"] for p in self.list_plans(ACTIVE, limit=1_000_000)]
        self._write("UPDATE plans SET status = 'queued', progress = 0, best_cost = NULL, started = NULL, "
                    "updated = ? WHERE status = 'running'", (now,))
        flights = [f["id"] for f in self.list_flights(ACTIVE, limit=1_000_000)]
        self._write("UPDATE flights SET status = 'failed', finished = ?, updated = ?, error = 'interrupted: the server "
                    "stopped during this flight; it was not re-flown (check the vehicle before flying again)' "
                    "WHERE status IN ('queued', 'running')", (now, now))
        return plans, flights
