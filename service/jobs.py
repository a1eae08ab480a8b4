"""Job lifecycle: the queue of plans and flights, their status in the store, cancellation,
time limits and recovery after a restart.

- A plan is driven by one of ``workers`` driver threads in the API process, which only submit
  its steps to the backend (``service.plan_driver``, ``service.workers``) and wait: the
  preparation (the route problem, the reference paths), every leg in parallel and the join all
  run there (``service.plan_runner``), so nothing heavy holds the API process's GIL. The driver writes
  progress (throttled, not fsynced) and the final result (fsynced) to the store, which is what
  ``GET /plans/{id}`` and the SSE stream read.
- A flight is I/O (MAVLink over UDP, a SITL subprocess): it runs in a thread of its own, one
  flight per vehicle at a time.
- Status machine: plan queued -> running -> done | failed | cancelled; flight queued -> running
  -> done | failed. On start, ``Store.recover`` puts interrupted plans back in the queue and
  fails interrupted flights, then the queue is refilled from the store, oldest first.
"""
from __future__ import annotations

import concurrent.futures as cf
import logging
import queue
import threading
import time
import traceback
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mapping import MapError
from planner import PlanError
from service.diskspace import DiskFull
from service.flight_runner import end_flight, run_flight
from service.plan_driver import run_plan
from service.retention import purge_expired
from service.schemas import PlanSpec
from service.store import Status, Store
from service.workers import JobCancelled, JobTimeout, LocalBackend, MapSource, RayBackend, WorkerCrashed, make_backend

if TYPE_CHECKING:
    from service.diskspace import DataDisk
    from service.maps import MapRegistry
    from service.settings import Settings

log = logging.getLogger("corridor.jobs")

PROGRESS_EVERY_S = 0.25


class JobManager:
    def __init__(self, settings: Settings, store: Store, maps: MapRegistry, disk: DataDisk | None = None) -> None:
        self.settings = settings
        self.store = store
        self.maps = maps
        self.disk = disk  # service.diskspace.DataDisk: whether the data folder's disk is full
        self.backend: LocalBackend | RayBackend | None = None  # None until start()
        self._queue: queue.Queue[str | None] = queue.Queue()
        self._queued: set[str] = set()
        self._cancel: dict[str, threading.Event] = {}
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._drivers: list[threading.Thread] = []
        self._flights = ThreadPoolExecutor(max_workers=max(len(settings.vehicles), 1), thread_name_prefix="flight")
        self._busy_vehicles: set[str] = set()
        self._flight_stops: dict[str, threading.Event] = {}
        self._backend_lock = threading.Lock()
        self.backend_error: str | None = None  # set while the pool is broken and could not be rebuilt
        self._monitor: threading.Thread | None = None

    @property
    def worker_count(self) -> int:
        return self.backend.workers if self.backend is not None else self.settings.workers

    # -- lifecycle -------------------------------------------------------------------------
    def start(self) -> None:
        requeue, interrupted = self.store.recover()
        if requeue:
            log.warning("re-queued %d plan(s) from the previous run: %s", len(requeue), requeue)
        if interrupted:
            log.warning("marked %d interrupted flight(s) failed: %s", len(interrupted), interrupted)
        self.backend = self._new_backend()
        self._monitor = threading.Thread(target=self._watch_backend, name="backend-watch", daemon=True)
        self._monitor.start()
        for i in range(self.worker_count):
            t = threading.Thread(target=self._drive, name=f"plan-driver-{i}", daemon=True)
            t.start()
            self._drivers.append(t)
        for pid in requeue:
            self.submit_plan(pid)
        threading.Thread(target=self._warm_octrees, name="octree-warm-up", daemon=True).start()

    def start_workers(self) -> None:
        """The backend's workers start now and import what their tasks need (``service.workers``),
        called when the server is ready: the first plan does not wait for that."""
        self.backend.start_workers()  # type: ignore[union-attr]  # set by start(), called before this

    def _warm_octrees(self) -> None:
        """Octree statistics of the maps that lack them (the scenes at first start), computed
        on the workers in the background so the first ``GET /maps/{id}`` need not wait."""
        for row in self.store.list_maps():
            if self._stopping.is_set():
                return
            if not row.get("octree"):
                try:
                    self.maps.octree(row["id"], run=self.run_task)
                except Exception as exc:  # a reference figure: computed again on demand
                    log.warning("octree of map %s: %s", row["id"], exc)

    def stop(self) -> None:
        """Stop accepting work; running plans are stopped and left ``queued`` in the store so
        the next start runs them again."""
        self._stopping.set()
        with self._lock:
            for ev in self._cancel.values():
                ev.set()
        for _ in self._drivers:
            self._queue.put(None)
        if self.backend is not None:
            self.backend.shutdown()  # kills running tasks at once: no waiting for a leg to finish
        end = time.time() + 3.0
        for t in self._drivers:
            t.join(timeout=max(end - time.time(), 0.0))
        self._flights.shutdown(wait=False, cancel_futures=True)

    # -- the worker backend: watched and rebuilt ---------------------------------------------
    def _new_backend(self) -> LocalBackend | RayBackend:
        b = make_backend(self.settings)
        if hasattr(b, "on_worker"):
            b.on_worker = self._record_workers
        return b

    def _record_workers(self, plan_id: str, pids: list[int]) -> None:
        try:
            self.store.update_plan(plan_id, durable=False, workers=pids)
        except DiskFull:  # a detail: the plan goes on
            pass

    def backend_healthy(self) -> tuple[bool, str]:
        b = self.backend
        if b is None:
            return False, "not started"
        try:
            return b.healthy()
        except Exception as exc:  # pragma: no cover - a check must not raise
            return False, f"{type(exc).__name__}: {exc}"

    def heal(self) -> bool:
        """Replace a broken backend with a new one (the old one's running tasks fail and their
        plans are re-run by their drivers). Returns whether the backend is healthy after."""
        with self._backend_lock:
            ok, why = self.backend_healthy()
            if ok or self._stopping.is_set():
                return ok
            log.error("worker backend broken (%s): starting a new one", why)
            old = self.backend
            try:
                self.backend = self._new_backend()
                self.backend.start_workers()
            except Exception as exc:
                self.backend_error = f"{why}; a new worker pool could not be started: {type(exc).__name__}: {exc}"
                log.error("%s", self.backend_error)
                return False
            self.backend_error = None
        threading.Thread(target=_shutdown_quietly, args=(old,), name="old-backend-stop", daemon=True).start()
        return True

    def _watch_backend(self) -> None:
        while not self._stopping.wait(1.0):
            ok, why = self.backend_healthy()
            if not ok:
                if not self.heal() and self.backend_error is None:
                    self.backend_error = why
            self._purge_expired()

    def run_task(self, fn: Callable[..., Any], *args: Any, timeout_s: float = 600.0) -> Any:
        """One task on the worker pool, waited for (map building, octree statistics, voxels:
        CPU work the API process must not do). The task's own errors (MapError, ...) pass
        through; a broken pool is rebuilt and the call retried once."""
        for attempt in (1, 2):
            backend = self.backend
            try:
                # None before start() (create_app(start_jobs=False)): the AttributeError is handled
                # below as a broken pool, and heal() starts a backend for the retry
                return backend.call(  # type: ignore[union-attr]  # see above
                    fn, *args, deadline=time.time() + timeout_s)
            except JobTimeout:
                raise TimeoutError(f"the task ran longer than {timeout_s:g} s") from None
            except WorkerCrashed:
                raise
            except Exception as exc:
                if attempt == 2 or not self._pool_broke(backend, exc):
                    raise
                self.heal()

    _last_purge = 0.0

    def _purge_expired(self) -> None:
        days = float(getattr(self.settings, "retention_days", 0) or 0)
        if days <= 0 or time.time() - self._last_purge < self.settings.retention_check_s:
            return
        self._last_purge = time.time()
        try:
            purge_expired(self, time.time() - days * 86400)
        except Exception:
            log.exception("retention: purge failed")

    # -- plans -----------------------------------------------------------------------------
    def submit_plan(self, plan_id: str) -> None:
        with self._lock:
            if plan_id in self._queued:
                return
            self._queued.add(plan_id)
        self._queue.put(plan_id)

    def cancel_plan(self, plan_id: str) -> None:
        self.store.request_cancel(plan_id)
        with self._lock:
            ev = self._cancel.get(plan_id)
        if ev is not None:
            ev.set()

    def _drive(self) -> None:
        while True:
            pid = self._queue.get()
            if pid is None or self._stopping.is_set():
                return
            with self._lock:
                self._queued.discard(pid)
            try:
                self._run_plan(pid)
            except Exception:  # never let a driver thread die
                log.exception("plan %s: unexpected error in the driver", pid)

    def _run_plan(self, pid: str) -> None:
        row = self.store.get_plan(pid)
        if row is None or row["status"] != Status.queued or row["cancel_requested"]:
            return
        spec = PlanSpec.model_validate(row["request"])
        ev = threading.Event()
        with self._lock:
            self._cancel[pid] = ev
        started = time.time()
        self.store.update_plan(pid, status=Status.running.value, started=started, progress=0.0, best_cost=None, error=None,
                               attempts=(row["attempts"] or 0) + 1)
        deadline = started + (spec.time_limit_s or self.settings.plan_time_limit_s)
        last = [0.0]

        def progress(fraction: float, best_cost: float | None) -> None:
            now = time.time()
            if now - last[0] >= PROGRESS_EVERY_S or fraction >= 1.0:
                last[0] = now
                bc = float(best_cost) if best_cost is not None and best_cost == best_cost and abs(best_cost) < 1e300 else None
                try:
                    self.store.update_plan(pid, durable=False, progress=float(min(max(fraction, 0.0), 1.0)), best_cost=bc)
                except DiskFull:  # progress is worthless next to the plan itself: it goes on
                    pass

        def should_stop() -> bool:
            if ev.is_set():
                return True
            if time.time() > deadline:
                return True
            return False

        try:
            backend = self.backend
            result = run_plan(pid, spec, self._map_source(backend, spec.map_id),
                              backend,  # type: ignore[arg-type]  # None: _map_source raised already (a broken pool)
                              progress=progress, should_stop=should_stop, deadline=deadline)
            if ev.is_set():
                raise JobCancelled("cancelled")
        except Exception as exc:
            # the row is None only if the plan was deleted while it ran (cancelled and deleted between
            # _run_plan's read and its update to running): a TypeError, logged by _drive
            if self._stopping.is_set() and not self.store.get_plan_status(pid)[  # type: ignore[index]  # see above
                    "cancel_requested"]:
                # the server is stopping: the plan runs again at the next start
                self.store.update_plan(pid, status=Status.queued.value, progress=0.0, best_cost=None, started=None)
                return
            if self._pool_broke(backend, exc) and not ev.is_set():
                attempts = (row["attempts"] or 0) + 1
                why = f"{type(exc).__name__}: {exc}"
                if self.heal() and attempts < 2:
                    log.warning("plan %s: the worker pool broke under it (%s); re-running it", pid, why)
                    self.store.update_plan(pid, status=Status.queued.value, progress=0.0, best_cost=None, started=None,
                                           only_if_active=True)
                    self.submit_plan(pid)
                    return
                self.store.update_plan(pid, status=Status.failed.value, finished=time.time(),
                                       error=f"the worker pool broke while running this plan ({why})"
                                             + (" and could not be restarted" if self.backend_error else
                                                f"; it was run {attempts} times"))
                return
            self._fail(pid, spec, exc)
            return
        finally:
            with self._lock:
                self._cancel.pop(pid, None)
        try:
            n = self.store.update_plan(pid, status=Status.done.value, finished=time.time(), progress=1.0, result=result,
                                       best_cost=result.get("cost"))
        except DiskFull as exc:  # the result does not fit: the plan ends failed, saying why
            n = self.store.update_plan(pid, status=Status.failed.value, finished=time.time(),
                                       error=f"the result could not be stored: {exc}")
        if not n:  # pragma: no cover
            log.error("plan %s: could not store the result", pid)

    def _map_source(self, backend: LocalBackend | RayBackend | None, map_id: str) -> MapSource:
        """How the plan's tasks reach its map (the file, or on Ray the object store)."""
        path = self.maps.path(map_id)
        if path is None:
            raise MapError(f"map {map_id!r} was deleted before the plan ran")
        return backend.map_source(str(path), lambda: self.maps.load(map_id))  # type: ignore[union-attr]  # None: handled as a broken pool

    def _pool_broke(self, backend: LocalBackend | RayBackend | None, exc: Exception) -> bool:
        """The plan failed because the pool under it broke (not because of the plan)."""
        if isinstance(exc, (JobCancelled, JobTimeout, WorkerCrashed)):
            return False
        if backend is not self.backend:  # replaced while the plan ran
            return True
        try:
            ok, _ = backend.healthy() if backend is not None else (False, "not started")
        except Exception:
            ok = False
        return not ok or isinstance(exc, (ConnectionError, EOFError, BrokenPipeError, cf.CancelledError))

    def _fail(self, pid: str, spec: PlanSpec, exc: Exception) -> None:
        if isinstance(exc, JobCancelled):
            self.store.update_plan(pid, status=Status.cancelled.value, finished=time.time(), error="cancelled by request")
            return
        if isinstance(exc, JobTimeout):
            lim = spec.time_limit_s or self.settings.plan_time_limit_s
            self.store.update_plan(pid, status=Status.failed.value, finished=time.time(),
                                   error=f"time limit exceeded: the plan ran longer than {lim:g} s and was stopped")
            return
        if isinstance(exc, WorkerCrashed):
            self.store.update_plan(pid, status=Status.failed.value, finished=time.time(), error=str(exc))
            return

        if isinstance(exc, (PlanError, MapError)):
            msg = str(exc)
        else:
            log.error("plan %s failed: %s", pid, "".join(traceback.format_exception(exc)))
            msg = f"internal error in the planner: {type(exc).__name__}: {exc}"
        self.store.update_plan(pid, status=Status.failed.value, finished=time.time(), error=msg)

    # -- flights ---------------------------------------------------------------------------
    def vehicle_busy(self, name: str) -> bool:
        with self._lock:
            return name in self._busy_vehicles

    def reserve_vehicle(self, name: str) -> bool:
        with self._lock:
            if name in self._busy_vehicles:
                return False
            self._busy_vehicles.add(name)
            return True

    def release_vehicle(self, name: str) -> None:
        with self._lock:
            self._busy_vehicles.discard(name)

    def submit_flight(self, flight_id: str) -> None:
        with self._lock:
            self._flight_stops[flight_id] = threading.Event()
        self._flights.submit(self._run_flight_safe, flight_id)

    def flight_stop_event(self, flight_id: str) -> threading.Event | None:
        with self._lock:
            return self._flight_stops.get(flight_id)

    def stop_flight(self, flight_id: str) -> str:
        """Cancel a queued flight at once; ask a running one to return and land (``fly_plan``'s
        ``stop_event``). Returns the flight's status after the request."""
        n = self.store.cancel_queued_flight(flight_id)
        ev = self.flight_stop_event(flight_id)
        if ev is not None:
            ev.set()
        if n:
            return Status.cancelled.value
        self.store.update_flight(flight_id, stop_requested=1)
        return str((self.store.get_flight(flight_id) or {}).get("status", "unknown"))

    def _run_flight_safe(self, fid: str) -> None:
        row = self.store.get_flight(fid)
        try:
            run_flight(self, fid)
        except Exception as exc:
            log.error("flight %s failed:\n%s", fid, traceback.format_exc())
            end_flight(self, fid, status=Status.failed.value, error=f"internal error: {type(exc).__name__}: {exc}")
        finally:
            with self._lock:
                self._flight_stops.pop(fid, None)
            if row is not None:
                self.release_vehicle(row["vehicle"])

    def flight_dir(self, fid: str) -> Path:
        d = Path(self.settings.data_dir) / "flights" / fid
        d.mkdir(parents=True, exist_ok=True)
        return d


def _shutdown_quietly(backend: LocalBackend | RayBackend) -> None:
    try:
        backend.shutdown()
    except Exception:  # it was broken already
        pass
