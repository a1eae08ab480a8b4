"""Run one flight job in its thread: the stored plan -> mission -> the configured vehicle (the
built-in SITL vehicle is launched for the flight and stopped after) -> track, tlog, report."""
from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flight.errors import FlightError
from flight.odometry_model import OdometryErrorModel
from flight.profile import Profile
from flight.run import fly_plan
from flight.vehicles import VehicleSpec
from mapping.jsonable import json_safe
from service.diskspace import DiskFull, is_disk_full

if TYPE_CHECKING:
    from service.jobs import JobManager
    from service.settings import Settings

log = logging.getLogger("corridor.flights")

#: what a flight writes besides its telemetry log, removed when the store needs the room for
#: the flight's final state (the tlog, the record of what was flown, stays)
DERIVED_FILES = ("report.png", "track.csv", "track_partial.csv", "mission.plan", "mission_items.json", "series.json")


def report_dict(rep: Any) -> dict[str, Any]:
    """A tracking report (object with ``to_json``/``as_dict``, or a dict) as JSON-safe dict."""

    for attr in ("to_json", "as_dict", "summary"):
        if hasattr(rep, attr) and not isinstance(rep, dict):
            rep = getattr(rep, attr)()
            break
    doc: dict[str, Any] = json_safe(rep)
    return doc


def public_doc(doc: Any, folders: dict[str, str]) -> Any:  # a JSON value of doc's shape
    """``doc`` with each server folder in ``folders`` replaced by what a client may see (a
    flight's files by their names, the PX4 build by a word): reports and progress are API
    responses, and the flight layer writes absolute paths into them."""
    text = json.dumps(doc)
    for folder, public in sorted(folders.items(), key=lambda kv: -len(kv[0])):  # the longest first
        if folder:
            text = text.replace(folder.rstrip("/") + "/", public + "/" if public else "").replace(folder.rstrip("/"), public or ".")
    return json.loads(text)


def server_folders(settings: Settings, out: Path | None = None) -> dict[str, str]:
    """The server's folders a flight's documents may name, and what each becomes."""
    folders = {str(Path(settings.data_dir).resolve()): "data", str(settings.data_dir): "data"}
    if out is not None:
        folders.update({str(out): "", str(Path(out).resolve()): ""})
    if settings.px4_sitl:
        folders.update({str(settings.px4_sitl): "PX4 build", str(Path(settings.px4_sitl).resolve()): "PX4 build"})
    return folders


def _odometry(request: dict[str, Any]) -> OdometryErrorModel | None:

    fields = request.get("odometry")
    return OdometryErrorModel.create(**fields) if fields is not None else None


def run_flight(jobs: JobManager, fid: str) -> None:

    store, settings = jobs.store, jobs.settings
    row = store.get_flight(fid)
    if row is None or row["status"] != "queued":
        return
    plan = store.get_plan(row["plan_id"])
    vehicle = settings.vehicle(row["vehicle"])
    out = jobs.flight_dir(fid)
    folders = server_folders(settings, out)
    store.update_flight(fid, status="running", started=time.time(), out_dir=str(out),
                        progress={"phase": "starting"})
    last = [0.0]

    def progress(info: dict[str, Any]) -> None:
        now = time.time()
        if now - last[0] >= 0.5:
            last[0] = now

            try:
                store.update_flight(fid, durable=False, progress=public_doc(json_safe(dict(info)), folders))
            except DiskFull:  # progress is worthless next to the flight itself: it flies on
                pass

    profile = Profile.from_json(row["request"].get("profile"))
    if plan is None or vehicle is None:  # neither goes while a flight of theirs is queued: never here
        raise LookupError(f"flight {fid}: its plan {row['plan_id']!r} or vehicle {row['vehicle']!r} is gone")
    try:
        m = jobs.maps.load(plan["map_id"])
    except KeyError:
        m = None
    target = {"sim": None, "px4-sitl": "px4-sitl"}.get(vehicle.kind, vehicle.url)
    try:
        spec = VehicleSpec(target, speedup=settings.sim_speedup, noise=settings.sim_noise, seed=settings.sim_seed,
                           px4_sitl=str(settings.px4_sitl) if settings.px4_sitl else None,
                           gps=row["request"].get("gps", "on"), odometry=_odometry(row["request"]))
        rep = fly_plan(plan["result"], spec, profile, out, progress=progress, corridor_map=m,
                       max_flight_s=settings.flight_time_limit_s, stop_event=jobs.flight_stop_event(fid),
                       accept_places=row["request"].get("accept_places") or [])
    except FlightError as exc:
        partial = getattr(exc, "report", None)   # a stall or a lost link still reports what was flown
        end_flight(jobs, fid, status="failed", error=str(exc),
                   **({"report": report_dict(partial)} if partial is not None else {}))
        return
    except OSError as exc:
        if not is_disk_full(exc):
            raise
        end_flight(jobs, fid, status="failed", error=f"the data folder's disk filled during the flight "
                   f"({exc.strerror or exc}): the flight went on and the vehicle landed, but its files "
                   "(telemetry log, track, report) are incomplete", progress={"phase": "landed"})
        return
    rep = report_dict(rep)
    if rep.get("aborted"):  # DELETE /flights/{id}: the vehicle landed where it was
        end_flight(jobs, fid, status="cancelled", report=rep,
                   error="stopped by request: the vehicle landed where it was", progress={"phase": "stopped"})
        return
    if jobs.disk is not None and jobs.disk.full:  # the tlog stopped where the disk filled
        end_flight(jobs, fid, status="failed", report=rep, progress={"phase": "landed"},
                   error="the data folder's disk filled during the flight: the vehicle landed, the report is "
                         "partial and the telemetry log incomplete")
        return
    end_flight(jobs, fid, status="done", report=rep, progress={"phase": "done"})


def end_flight(jobs: JobManager, fid: str, **fields: Any) -> None:
    """Write a flight's final state. On a full disk (the reserve already spent) the flight's
    derived files are removed to make room, then the report is dropped: a flight must never
    stay ``running`` because its end could not be written."""
    store = jobs.store
    row = store.get_flight(fid) or {}
    folders = server_folders(jobs.settings, Path(row["out_dir"]) if row.get("out_dir") else None)
    fields = {**{k: public_doc(v, folders) if isinstance(v, (dict, str)) else v for k, v in fields.items()},
              "finished": time.time()}
    try:
        store.update_flight(fid, **fields)
        return
    except DiskFull as exc:
        log.error("flight %s: its end could not be stored (%s): removing its derived files", fid, exc)
    out = row.get("out_dir")
    if out:  # the flight has a folder (none before it started)
        for name in DERIVED_FILES:
            (Path(out) / name).unlink(missing_ok=True)
    try:
        store.update_flight(fid, **fields)
    except DiskFull:
        fields.pop("report", None)
        fields["error"] = f"{fields.get('error') or 'ended'}; the report did not fit on the full disk"
        store.update_flight(fid, **fields)
