"""``/health``: liveness plus queue depth and worker count (cheap: two COUNTs). ``degraded``
(still 200, so a load balancer keeps the reads) when the worker pool is broken and could not be
rebuilt (plans are accepted but will not run until it is), when it runs fewer legs at once
than configured (a Ray cluster that lost a node: plans run, slower), and when the data folder's
disk is full (``problem`` says so: new work is refused with 507 until space is freed)."""
from __future__ import annotations

from fastapi import APIRouter, Request

from service import __version__
from service.dependencies import JobsDep, SettingsDep, StoreDep
from service.jobs import JobManager
from service.schemas import Health
from service.store import Status

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health, summary="liveness, queue depth, workers")
def health(request: Request, settings: SettingsDep, store: StoreDep, jobs: JobsDep) -> Health:

    ok, why = jobs.backend_healthy()
    problem = (jobs.backend_error or (None if ok else why) or request.app.state.disk.problem()
               or _capacity_problem(jobs))
    return Health(status="ok" if problem is None else "degraded", problem=problem, backend=settings.backend,
                  workers=jobs.worker_count, queue_depth=store.count_plans(Status.queued),
                  running_plans=store.count_plans(Status.running), running_flights=store.count_flights(Status.running),
                  version=__version__, reads_need_token=not settings.public_reads)


def _capacity_problem(jobs: JobManager) -> str | None:
    backend = jobs.backend
    return backend.capacity_problem() if backend is not None else None
