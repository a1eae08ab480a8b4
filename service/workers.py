"""Where the heavy work runs: worker processes on this machine (``LocalBackend``) or tasks on a
Ray cluster (``RayBackend``). Both offer the same calls, used by ``service.plan_driver``:

- ``legs(plan_id, tasks, ...)``: the legs of a plan in parallel (``plan_route(leg_map=...)``),
  results yielded in order as they arrive;
- ``call(fn, *args, ...)``: one task (a plan's preparation and its join, map building, ...);
- ``map_source(path, load)``: how a task reaches a map (``MapSource``): the file, which local
  workers share with the API process, or on Ray the map in the object store.

Progress and cancellation cross the process boundary. Locally a ``multiprocessing`` Manager
holds a queue the legs report ``(plan, leg, fraction, best cost)`` on (throttled) and a dict of
stop flags the legs' iteration callback reads, so a cancelled or over-time plan stops at the
next iteration; a leg that does not stop within ``STOP_GRACE_S`` is stopped by force (pebble
kills the worker process running it and starts a fresh one). On Ray, progress arrives per
finished leg and stopping is ``ray.cancel(force=True)``. A local worker that dies (segfault, OOM
kill) raises ``WorkerCrashed`` for the job whose task it held; the pool replaces the worker
and other jobs carry on. On Ray a task lost with its node or worker runs again on a live node
(bounded), and ``capacity_problem`` reports a cluster smaller than configured (``/health``).

Workers are forked by a multiprocessing forkserver (not forked from the API process: it has
threads and an event loop; a forkserver is a clean single-threaded process started for this
purpose, so forking from it is safe). The forkserver imports the tasks' modules once
(``service.worker_preload``), so a worker, and the replacement of one, starts in a fraction of
a CPU-second where a spawned one re-imported Python, the project and the planner (the
replacement of a force-stopped worker: 0.08-0.17 CPU-s, 0.35-0.43 s; spawned 3.0-4.4 CPU-s, 6-7 s). Workers run at a lower priority (``os.nice``) so the API stays responsive when every
core is busy planning, and use one thread each for numba/BLAS so N workers use N cores. The
Manager is still spawned: it starts with the backend, before the server serves, and would
otherwise wait for the forkserver's imports.
"""
from __future__ import annotations

import concurrent.futures as cf
import importlib
import logging
import multiprocessing
import os
import queue as _q
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator, MutableMapping
from dataclasses import dataclass
from multiprocessing.managers import SyncManager
from types import ModuleType
from typing import TYPE_CHECKING, Any, Protocol

import pebble
from pebble import ProcessExpired

from mapping import Map
from mapping.interface import CorridorMap
from service.parent_watch import die_with_parent

if TYPE_CHECKING:
    from service.settings import Settings

POLL_S = 0.1
STOP_GRACE_S = 3.0
LOST_TASK_ATTEMPTS = 3  # runs of a Ray task whose node or worker keeps dying before the job fails
REPORT_EVERY_S = 0.2
MAPS_IN_STORE = 4  # maps a RayBackend keeps in the object store (map_source)
log = logging.getLogger(__name__)
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


class JobCancelled(Exception):
    """The job was cancelled (by DELETE or by the server shutting down)."""
class JobTimeout(Exception):
    """The job ran past its time limit."""
class PoolBroken(RuntimeError):
    """The pool the job's tasks were on broke or was replaced (the job can run again)."""
class WorkerCrashed(Exception):
    """The worker process (or Ray worker) running the job's task died."""
# ---------------------------------------------------------------------------------------------
# Worker side (runs in the worker processes)

_MAPS: OrderedDict[str, CorridorMap] = OrderedDict()


#: the modules of a plan's tasks (the planner, numba, scipy: 1.4 CPU-s beside a process's own
#: 1.2 s start), imported by the local workers' forkserver as it starts, once the server is idle
#: (``service.worker_preload``), so the workers it forks have them: a server's first plan used
#: to wait for them in each worker. The other tasks' modules (maps from uploads 0.3 s, replays
#: 0.6 s) are left to the first such task in each worker.
WARM_MODULES = ("service.plan_runner",)


def init_worker(nice: int, warm: tuple[str, ...] = (), server: int | None = None) -> None:
    """Runs once in every local worker process: lower priority, then the modules in ``warm``
    (already imported by the forkserver, unless that failed there). ``server``: the server's
    pid, watched by a worker whose parent is the forkserver (``die_with_parent``)."""
    die_with_parent(server)
    for k in THREAD_ENV:
        os.environ.setdefault(k, "1")
    if nice:
        try:
            os.nice(nice)
        except OSError:  # not permitted: run at normal priority
            pass
    warm_imports(warm)


def warm_imports(names: tuple[str, ...]) -> None:
    """Import ``names`` now. An import that fails is left to the task that needs the module
    (it raises there, as it would have without the warm-up): an initializer that raised would
    end the worker, and pebble would start it again and again."""
    for name in names:
        try:
            importlib.import_module(name)
        except Exception as exc:
            log.warning("worker warm-up: importing %s failed (%s: %s)", name, type(exc).__name__, exc)


def _started() -> None:
    """The task ``LocalBackend.start_workers`` schedules: pebble starts its workers on the first task."""


def worker_map(path: str) -> CorridorMap:
    """The map at ``path``, loaded once per worker process (a few kept)."""
    m = _MAPS.get(path)
    if m is None:

        m = _MAPS[path] = Map.load(path)
        while len(_MAPS) > 4:
            _MAPS.popitem(last=False)
    return m


#: a leg's search in a worker: ``fn(task, callback)``, the callback taking (iteration, best cost)
#: and answering whether to stop
LegFn = Callable[[Any, Callable[[int, float], bool]], Any]


class MapSource(Protocol):
    """A map as a task on the backend reaches it (``LocalBackend.map_source``,
    ``RayBackend.map_source``): picklable, and loaded in the worker."""

    def load(self) -> Any: ...


@dataclass(frozen=True)
class MapFile:
    """A map file the local workers read themselves (the API process's disk): loaded once per
    worker process (``worker_map``)."""

    path: str

    def load(self) -> Any:
        return worker_map(self.path)


@dataclass(frozen=True)
class MapInObjectStore:
    """A map put in Ray's object store once (Ray workers may be on machines without the map
    file); ``key`` names it in the worker's cache of maps, so a worker deserialises it once."""

    key: str
    ref: Any  # ray.ObjectRef

    def load(self) -> Any:
        m = _MAPS.get(self.key)
        if m is None:
            import ray  # optional extra (ray backend)

            m = _MAPS[self.key] = ray.get(self.ref)
            while len(_MAPS) > 4:
                _MAPS.popitem(last=False)
        return m


def run_leg(fn: LegFn, task: Any, plan_id: str, index: int, channel: _q.Queue[Any] | None,
            flags: MutableMapping[str, bool] | None) -> Any:
    """One leg in a worker: ``fn(task, callback)``, reporting progress (a fraction of
    ``task.iterations``) and stopping when the plan's flag is set. The leg arrives whole: its
    pickle carries the leg region's clearance grid (a few MB) and ``LegProblem.__setstate__``
    rebuilds the views on it (``service.plan_driver.StashedLeg``: pickled by the worker that
    built it, unpickled here)."""
    iterations = max(int(task.iterations), 1)
    last = [0.0]

    def callback(it: int, best: float) -> bool:
        now = time.monotonic()
        if now - last[0] < REPORT_EVERY_S and it < iterations:
            return False
        last[0] = now
        try:
            if channel is not None:  # the pid: which worker runs which leg (tests, diagnostics)
                channel.put((plan_id, index, it / iterations, float(best), os.getpid()))
            return bool(flags is not None and flags.get(plan_id))
        except Exception as exc:
            # The Manager (progress queue, stop flags) is gone. Stopping quietly here used to
            # hand back a leg cut short as if it were finished; failing the leg with a
            # connection error lets the job manager rebuild the pool and run the plan again.
            # (If the server itself died, die_with_parent ends this process anyway.)
            raise ConnectionError(f"the progress/stop-flag manager is unreachable ({type(exc).__name__})") from None

    return fn(task, callback)


def _call(fn: Callable[..., Any], args: tuple[Any, ...]) -> Any:
    return fn(*args)


def _stop_exc(deadline: float | None) -> Exception:
    return JobTimeout("time limit exceeded") if deadline is not None and time.time() > deadline else JobCancelled("cancelled")


def _crash_message(exc: BaseException) -> str:
    code = getattr(exc, "exitcode", None)
    sig = f", killed by signal {-code}" if isinstance(code, int) and code < 0 else ""
    return f"worker process died while running this job (exit code {code}{sig})"


# ---------------------------------------------------------------------------------------------
# Local process pool


class LocalBackend:
    """A pebble ``ProcessPool`` of ``workers`` processes forked by the forkserver (pebble rather than
    ``concurrent.futures.ProcessPoolExecutor``: it can stop one running task and survives a
    worker dying, where the executor breaks as a whole)."""

    name = "local"

    def __init__(self, workers: int, nice: int = 10) -> None:
        for k in THREAD_ENV:  # inherited by the forkserver (started later) before it imports numba
            os.environ.setdefault(k, "1")
        ctx = multiprocessing.get_context("forkserver")
        # one forkserver per server process (multiprocessing's), started with the first worker
        # and kept by the pools that replace this one; the setting applies when it starts
        ctx.set_forkserver_preload(["service.worker_preload"])
        self.workers = int(workers)
        self.pool = pebble.ProcessPool(max_workers=self.workers, context=ctx, initializer=init_worker,
                                       initargs=(nice, WARM_MODULES, os.getpid()))

        self._manager = SyncManager(ctx=multiprocessing.get_context("spawn"))
        self._manager.start(die_with_parent)
        self.channel = self._manager.Queue()
        self.flags = self._manager.dict()
        self._listeners: dict[str, Callable[[int, float, float], None]] = {}
        self.on_worker: Callable[[str, list[int]], None] | None = None  # (plan id, its worker pids)
        self._pids: dict[str, list[int]] = {}
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read_progress, name="progress-reader", daemon=True)
        self._closing = False
        self._pool_started = threading.Event()  # start_workers: the pool's first workers are up
        self._reader.start()

    def start_workers(self) -> None:
        """Start the worker processes now (pebble starts them at the first task), and with the
        first of them the forkserver, which imports the tasks' modules (``WARM_MODULES``) before
        the first plan. Called once the server is ready to serve: the forkserver runs at the
        server's priority (only the workers it forks lower theirs, in ``init_worker``), and its
        start-up would otherwise compete with the server's. From a thread of its own: pebble
        starts its workers in the thread that first schedules a task (or asks ``active``), and
        a forkserver's first worker waits for the forkserver's imports, seconds in which that
        thread, and every other one asking the pool, waits (``healthy`` leaves the pool alone
        until then)."""
        threading.Thread(target=self._start_pool, name="worker-pool-start", daemon=True).start()

    def _start_pool(self) -> None:
        try:
            self.pool.schedule(_started)
        finally:
            self._pool_started.set()

    # progress ------------------------------------------------------------------------------
    def listen(self, plan_id: str, fn: Callable[[int, float, float], None] | None) -> None:
        with self._lock:
            if fn is None:
                self._listeners.pop(plan_id, None)
                self._pids.pop(plan_id, None)
                try:
                    self.flags.pop(plan_id, None)
                except Exception:  # the Manager is gone: the pool is being rebuilt
                    pass
            else:
                self._listeners[plan_id] = fn

    def _read_progress(self) -> None:
        while not self._closing:
            try:
                plan_id, index, frac, best, pid = self.channel.get(timeout=0.5)
            except _q.Empty:
                continue
            except Exception:  # the Manager died (EOFError, ConnectionRefusedError, ...)
                return
            with self._lock:
                fn = self._listeners.get(plan_id)
                pids = self._pids.setdefault(plan_id, [])
                new_pid = fn is not None and pid not in pids
                if new_pid:
                    pids.append(pid)
            if new_pid and self.on_worker is not None:
                try:
                    self.on_worker(plan_id, list(pids))
                except Exception:
                    pass
            if fn is not None:
                try:
                    fn(index, frac, best)
                except Exception:  # a listener error must not stop the reader
                    pass

    # tasks ---------------------------------------------------------------------------------
    def submit(self, fn: Callable[..., Any], *args: Any) -> cf.Future[Any]:
        return self.pool.schedule(_call, args=(fn, args))

    def legs(self, plan_id: str, fn: LegFn, tasks: list[Any], *, deadline: float | None,
             should_stop: Callable[[], bool]) -> Iterator[Any]:
        futs = [self.submit(run_leg, fn, t, plan_id, i, self.channel, self.flags) for i, t in enumerate(tasks)]
        return self._iter(plan_id, futs, deadline, should_stop)

    def call(self, fn: Callable[..., Any], *args: Any, deadline: float | None = None,
             should_stop: Callable[[], bool] | None = None) -> Any:
        return next(self._iter(None, [self.submit(fn, *args)], deadline, should_stop))

    def _iter(self, plan_id: str | None, futs: list[cf.Future[Any]], deadline: float | None,
              should_stop: Callable[[], bool] | None) -> Iterator[Any]:
        stop_at = None
        try:
            for f in futs:
                while True:
                    try:
                        r = f.result(timeout=POLL_S)
                        break
                    except cf.TimeoutError:
                        pass
                    if self._closing or not self.pool.active:  # replaced or broken: its futures never end
                        raise PoolBroken("the worker pool stopped under this job")
                    now = time.time()
                    stopping = (should_stop is not None and should_stop()) or (deadline is not None and now > deadline)
                    if stopping and stop_at is None:
                        if plan_id is None:
                            raise _stop_exc(deadline)
                        try:
                            self.flags[plan_id] = True  # the legs stop at their next iteration
                        except Exception:  # no Manager: stop them by force
                            raise _stop_exc(deadline) from None
                        stop_at = now + STOP_GRACE_S
                    if stop_at is not None and now > stop_at:
                        raise _stop_exc(deadline)  # did not stop in time: stopped by force below
                yield r
        except ProcessExpired as exc:
            raise WorkerCrashed(_crash_message(exc)) from None
        finally:
            for f in futs:
                if not f.done():
                    f.cancel()  # pebble: stops the worker running it

    def map_source(self, path: str, load: Callable[[], Any]) -> MapSource:  # noqa: ARG002 (the interface's signature)
        """The workers read the map file themselves: nothing of the map crosses the pool."""
        return MapFile(str(path))

    def healthy(self) -> tuple[bool, str]:
        """Whether the pool can run tasks: pebble's pool breaks as a whole when a worker dies
        between tasks ("Unexpected error within the Pool"), and without the Manager progress
        and stop flags are gone."""
        if self._closing:
            return False, "shut down"
        if self._pool_started.is_set() and not self.pool.active:
            return False, "the worker pool broke (a worker process died between tasks)"
        proc = getattr(self._manager, "_process", None)
        if proc is not None and not proc.is_alive():
            return False, "the progress/stop-flag manager process died"
        if not self._reader.is_alive():
            return False, "the progress reader stopped (manager connection lost)"
        return True, ""

    def capacity_problem(self) -> str | None:
        """The pool has the configured number of workers while it is healthy (``healthy``)."""
        return None

    def shutdown(self) -> None:
        """Stop now: running tasks are killed with their workers (their jobs are re-queued by
        the job manager, which is shutting down too)."""
        self._closing = True
        self.pool.stop()  # type: ignore[no-untyped-call]  # pebble leaves Pool.stop unannotated
        self.pool.join(timeout=3)
        try:
            self._manager.shutdown()
        except Exception:
            pass


# ---------------------------------------------------------------------------------------------
# Ray


#: starts of a local Ray whose raylet did not register with its GCS in Ray's fixed 30 s
LOCAL_RAY_STARTS = 3


def _start_local_ray(ray: ModuleType, workers: int, kw: dict[str, Any]) -> None:
    """``ray.init`` of a Ray for this machine alone, started again (``LOCAL_RAY_STARTS`` in all)
    when its raylet did not register with the GCS within the 30 s Ray waits (a hard-coded wait in
    ``ray._private.node``; on a loaded 2-core machine the raylet starting beside the GCS and the
    service's own start-up can take longer, and the service then exited with 3 at start:
    tests/test_service_ray.py's flake). Any other error is raised at once."""
    for attempt in range(1, LOCAL_RAY_STARTS + 1):
        try:
            ray.init(num_cpus=workers, _node_ip_address="127.0.0.1", **kw)
            return
        except Exception as exc:
            if "timed out during startup" not in str(exc) or attempt == LOCAL_RAY_STARTS:
                raise
            log.warning("local Ray start %d of %d: %s; starting it again", attempt, LOCAL_RAY_STARTS, exc)
            ray.shutdown()


class RayBackend:
    """The same jobs as Ray tasks, for when one machine is not enough: ``address=None`` starts
    a local Ray with ``workers`` CPUs; ``"auto"`` or ``"ray://head:10001"`` joins a cluster.
    Each task asks for one CPU and carries its whole leg (distance field included: Ray workers
    may be on other machines without the map file). The project must be installed on the Ray
    workers (docker/compose.yaml does).

    A task lost with its node or its Ray worker (the raylet killed, the machine gone, the
    worker OOM-killed) is submitted again, up to ``LOST_TASK_ATTEMPTS`` runs in all, and Ray
    places it on a node that is alive; only a task that keeps losing its worker fails the job
    (``WorkerCrashed``). Ray's own ``max_retries`` is not used: a re-run here is counted and
    logged, and the task's own errors are never retried. ``workers`` is the cluster's live CPU
    count, and ``capacity_problem`` says when it is below the configured ``workers``."""

    name = "ray"

    def __init__(self, workers: int, address: str | None = None, nice: int = 10) -> None:
        try:
            import ray  # optional extra (ray backend)
        except ModuleNotFoundError as exc:
            raise RuntimeError('the Ray backend needs the ray extra: pip install "corridor-planner[ray]" '
                               '(or pip install -e ".[ray]"); --backend local needs nothing') from exc

        self.ray: ModuleType = ray  # the optional extra, imported here (attributes typed Any)
        if not ray.is_initialized():
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "ignore_reinit_error": True,
                        "runtime_env": {"env_vars": dict.fromkeys(THREAD_ENV, "1")}}
            if address:
                ray.init(address=address, **kw)
            else:  # a Ray for this machine alone: on loopback, not the interface address Ray would pick
                _start_local_ray(ray, int(workers), kw)
        self.configured = int(workers)
        self._remote = ray.remote(num_cpus=1, max_retries=0)(_ray_task)
        self._nice = nice
        self.on_worker: Callable[[str, list[str]], None] | None = None  # (plan id, "node id/worker id" of its legs)
        self._ran: dict[str, list[str]] = {}
        self._maps: OrderedDict[str, MapInObjectStore] = OrderedDict()
        self._lock = threading.Lock()

    # capacity ------------------------------------------------------------------------------
    def _cluster_cpus(self) -> float | None:
        try:
            return float(self.ray.cluster_resources().get("CPU", 0.0))
        except Exception:  # the cluster does not answer
            return None

    @property
    def workers(self) -> int:
        """CPUs on the cluster's live nodes now (the configured count while Ray does not answer)."""
        cpus = self._cluster_cpus()
        return int(cpus) if cpus is not None else self.configured

    def capacity_problem(self) -> str | None:
        """Why the cluster runs fewer legs at once than configured (a node lost), or None."""
        cpus = self._cluster_cpus()
        if cpus is None:
            return "the Ray cluster does not answer"
        if cpus >= self.configured:
            return None
        try:
            nodes = self.ray.nodes()
        except Exception:
            nodes = []
        lost = [n["NodeID"] for n in nodes if not n.get("Alive")]
        alive = len(nodes) - len(lost)
        return (f"the Ray cluster has {cpus:g} CPU(s), {self.configured} configured (CORRIDOR_WORKERS): "
                f"{alive} node(s) alive" + (f", lost: {', '.join(lost)}" if lost else ""))

    def healthy(self) -> tuple[bool, str]:
        return (True, "") if self.ray.is_initialized() else (False, "Ray is not initialised")

    def start_workers(self) -> None:
        """Nothing to do: Ray starts (and re-uses) its own worker processes."""

    # progress ------------------------------------------------------------------------------
    def listen(self, plan_id: str, fn: Callable[[int, float, float], None] | None) -> None:
        """Progress on Ray comes per finished leg (``plan_driver``); forgetting the plan's workers
        when it ends is all there is to do here."""
        if fn is None:
            with self._lock:
                self._ran.pop(plan_id, None)

    def _record(self, plan_id: str | None, ran_on: str) -> None:
        if plan_id is None:
            return
        with self._lock:
            ran = self._ran.setdefault(plan_id, [])
            if ran_on in ran:
                return
            ran.append(ran_on)
            ids = list(ran)
        if self.on_worker is not None:
            try:
                self.on_worker(plan_id, ids)
            except Exception:  # recording must not fail the plan
                pass

    # tasks ---------------------------------------------------------------------------------
    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:  # a ray.ObjectRef
        return self._remote.remote(fn, args, self._nice)

    def legs(self, plan_id: str, fn: LegFn, tasks: list[Any], *, deadline: float | None,
             should_stop: Callable[[], bool]) -> Iterator[Any]:
        return self._iter(plan_id, [(fn, (t,)) for t in tasks], deadline, should_stop, f"plan {plan_id}: leg")

    def call(self, fn: Callable[..., Any], *args: Any, deadline: float | None = None,
             should_stop: Callable[[], bool] | None = None) -> Any:
        return next(self._iter(None, [(fn, args)], deadline, should_stop, f"task {fn.__name__}"))

    def map_source(self, path: str, load: Callable[[], Any]) -> MapSource:
        """The map (``load()``, the API process's copy) put in the object store once per map file
        version (``MAPS_IN_STORE`` kept): serialising a large map holds the API process's GIL
        for a moment, once, not for every plan."""
        st = os.stat(path)
        key = f"{path}:{st.st_mtime_ns}:{st.st_size}"
        with self._lock:
            src = self._maps.get(key)
        if src is None:
            src = MapInObjectStore(key, self.ray.put(load()))
            with self._lock:
                self._maps[key] = src
                while len(self._maps) > MAPS_IN_STORE:
                    self._maps.popitem(last=False)
        return src

    def _wait(self, ref: Any, deadline: float | None, should_stop: Callable[[], bool] | None) -> None:
        while not self.ray.wait([ref], timeout=POLL_S)[0]:
            if should_stop is not None and should_stop():
                raise JobCancelled("cancelled")
            if deadline is not None and time.time() > deadline:
                raise JobTimeout("time limit exceeded")

    def _iter(self, plan_id: str | None, calls: list[tuple[Callable[..., Any], tuple[Any, ...]]],
              deadline: float | None, should_stop: Callable[[], bool] | None, what: str) -> Iterator[Any]:
        """The calls' results in order; a call lost with its node or worker is submitted again."""
        ray = self.ray
        from ray import exceptions as rex  # optional extra (ray backend)

        lost_errors = (rex.WorkerCrashedError, rex.NodeDiedError, rex.ObjectLostError)
        refs = [self.submit(fn, *args) for fn, args in calls]
        runs = [1] * len(refs)

        def rerun(i: int, exc: Exception) -> None:
            if runs[i] >= LOST_TASK_ATTEMPTS:
                raise WorkerCrashed(f"Ray worker died while running this job ({type(exc).__name__}; "
                                    f"{what} {i} ran {runs[i]} times, each time lost with its worker)") from None
            runs[i] += 1
            log.warning("%s %d lost with its Ray node or worker (%s): running it again (run %d of %d)",
                        what, i, type(exc).__name__, runs[i], LOST_TASK_ATTEMPTS)
            refs[i] = self.submit(calls[i][0], *calls[i][1])

        def rerun_lost_after(i: int) -> None:
            """Later tasks already known lost (same node) are submitted again now, not when reached."""
            ready, _ = ray.wait(refs[i + 1:], num_returns=len(refs) - i - 1, timeout=0)
            for j in range(i + 1, len(refs)):
                if refs[j] in ready:
                    try:
                        ray.get(refs[j], timeout=0)
                    except lost_errors as exc:
                        rerun(j, exc)
                    except Exception:  # its own error: raised when reached
                        pass

        finished = False
        try:
            for i in range(len(refs)):
                while True:
                    self._wait(refs[i], deadline, should_stop)
                    try:
                        value, ran_on = ray.get(refs[i])
                    except rex.RayTaskError as exc:  # re-raise the task's own exception (PlanError, ...)
                        inner = getattr(exc, "cause", None)
                        if not isinstance(inner, BaseException):
                            # unused-ignore: without the ray extra ``rex`` is Any and nothing is ignored
                            inner = exc.as_instanceof_cause()  # type: ignore[no-untyped-call, unused-ignore]  # unannotated in ray
                        raise inner from None
                    except lost_errors as exc:
                        rerun(i, exc)
                        rerun_lost_after(i)
                        continue
                    break
                self._record(plan_id, ran_on)
                yield value
            finished = True
        finally:
            if not finished:
                # stop what still runs; never cancel a finished task: Ray 2.61 aborts the whole
                # process ("Tried to complete task that was not pending") when a cancel races
                # with a task's completion
                done, pending = ray.wait(refs, num_returns=len(refs), timeout=0)
                for r in pending:
                    try:
                        ray.cancel(r, force=True)
                    except Exception:  # finished meanwhile
                        pass

    def shutdown(self) -> None:
        try:
            self.ray.shutdown()
        except Exception:
            pass


def _ray_task(fn: Callable[..., Any], args: tuple[Any, ...], nice: int) -> tuple[Any, str]:
    """A task on a Ray worker: the result, and where it ran ("node id/worker id", as
    ``ray list nodes`` / ``ray list workers`` name them)."""
    if not getattr(_ray_task, "_niced", False):
        init_worker(nice)
        _ray_task._niced = True  # type: ignore[attr-defined]  # a flag on the function: once per Ray worker process
    import ray  # optional extra (ray backend)

    ctx = ray.get_runtime_context()
    return fn(*args), f"{ctx.get_node_id()}/{ctx.get_worker_id()}"


def make_backend(settings: Settings) -> LocalBackend | RayBackend:
    if settings.backend == "ray":
        return RayBackend(settings.workers, settings.ray_address, settings.worker_nice)
    return LocalBackend(settings.workers, settings.worker_nice)
