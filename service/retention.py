"""Deleting what the service keeps: maps (their ``.npz``), plans, flights (their folder: track,
tlog, report picture) and replays (their folder), on request (``DELETE``) or by age
(``retention_days``: finished jobs older than that, checked once a minute by the job manager).

A map in use by a queued or running plan, a plan with a flight in the air, and a running
flight are not deleted (409): deletion never pulls a file from under a job."""
from __future__ import annotations

import logging
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from fastapi import HTTPException

from service.store import ACTIVE, Store

if TYPE_CHECKING:
    from service.jobs import JobManager
    from service.maps import MapRegistry


class PlanDocCache(Protocol):
    """A cache of finished plans' documents (``service.routers.plans``' ``_DocCache``)."""

    def drop(self, plan_id: str) -> None: ...

log = logging.getLogger("corridor.retention")


def _remove_tree(path: str | None, root: Path) -> None:
    """Remove a job's folder, only if it lies inside the data folder."""
    if not path:
        return
    p = Path(path).resolve()
    if root.resolve() in p.parents:
        shutil.rmtree(p, ignore_errors=True)


def delete_map(store: Store, maps: MapRegistry, map_id: str) -> None:
    row = store.get_map(map_id)
    if row is None:
        raise HTTPException(404, f"map {map_id!r} not found")
    if row["kind"] == "scene":
        raise HTTPException(409, f"map {map_id!r} is a benchmark scene (configured with CORRIDOR_SCENES); "
                                 "it is registered again at every start")
    if store.count_refs("plans", "map_id", map_id, active_only=True):
        raise HTTPException(409, f"map {map_id!r} is used by a queued or running plan; cancel it first")
    store.delete("maps", map_id)
    maps.forget(map_id)
    p = Path(row["path"])
    if p.parent.resolve() == maps.dir.resolve():
        p.unlink(missing_ok=True)


def delete_plan(store: Store, plan_id: str, docs_cache: PlanDocCache | None = None) -> None:
    row = store.get_plan_status(plan_id)
    if row is None:
        raise HTTPException(404, f"plan {plan_id!r} not found")
    if row["status"] in ACTIVE:
        raise HTTPException(409, f"plan {plan_id!r} is {row['status']}; cancel it first (DELETE /plans/{plan_id})")
    if store.count_refs("flights", "plan_id", plan_id, active_only=True):
        raise HTTPException(409, f"plan {plan_id!r} has a flight queued or in the air")
    store.delete("plans", plan_id)
    if docs_cache is not None:
        docs_cache.drop(plan_id)


def delete_flight(store: Store, data_dir: Path, flight_id: str) -> None:
    row = store.get_flight(flight_id)
    if row is None:
        raise HTTPException(404, f"flight {flight_id!r} not found")
    if row["status"] in ACTIVE:
        raise HTTPException(409, f"flight {flight_id!r} is {row['status']}; stop it first "
                                 f"(POST /flights/{flight_id}/abort)")
    store.delete("flights", flight_id)
    _remove_tree(row.get("out_dir"), data_dir)


def delete_replay(store: Store, data_dir: Path, replay_id: str) -> None:
    row = store.get_replay(replay_id)
    if row is None:
        raise HTTPException(404, f"replay {replay_id!r} not found")
    store.delete("replays", replay_id)
    _remove_tree(row.get("out_dir"), data_dir)


def purge_expired(jobs: JobManager, before: float) -> dict[str, int]:
    """Delete finished plans, flights and replays created before ``before``."""
    store, data = jobs.store, Path(jobs.settings.data_dir)
    old = store.expired(before)
    n = {"flights": 0, "replays": 0, "plans": 0}
    for f in old["flights"]:
        store.delete("flights", f["id"])
        _remove_tree(f.get("out_dir"), data)
        n["flights"] += 1
    for r in old["replays"]:
        store.delete("replays", r["id"])
        _remove_tree(r.get("out_dir"), data)
        n["replays"] += 1
    for p in old["plans"]:
        if not store.count_refs("flights", "plan_id", p["id"], active_only=True):
            store.delete("plans", p["id"])
            n["plans"] += 1
    if any(n.values()):
        log.info("retention: deleted %s", n)
    return n
