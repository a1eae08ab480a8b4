"""``/health``: liveness plus queue depth and worker count (cheap: two COUNTs)."""
from __future__ import annotations

from fastapi import APIRouter, Depends

from service.dependencies import get_jobs, get_settings, get_store
from service.schemas import Health

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health, summary="liveness, queue depth, workers")
def health(settings=Depends(get_settings), store=Depends(get_store), jobs=Depends(get_jobs)) -> Health:
    from service import __version__

    return Health(status="ok", backend=settings.backend, workers=jobs.worker_count,
                  queue_depth=store.count_plans("queued"), running_plans=store.count_plans("running"),
                  running_flights=store.count_flights("running"), version=__version__)
