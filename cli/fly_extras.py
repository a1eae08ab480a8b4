"""What ``corridor fly`` adds for operators and CI, kept out of ``cli/fly_cmd.py``'s main flow:
a progress bar (tqdm) or ``--quiet``, JUnit XML (``--junit FILE``, also for ``corridor
replay``), and flying a QGroundControl ``.plan`` as it is (its own items and planned home)."""
from __future__ import annotations

import argparse
import json
import sys
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path


def add_options(p: argparse.ArgumentParser, *, progress: bool = True) -> None:
    if progress:
        p.add_argument("--quiet", "-q", action="store_true", help="no progress bar or per-item lines (the summary is still printed)")
    p.add_argument("--junit", metavar="FILE.xml", default=None,
                   help="also write the checks as a JUnit XML test suite (for CI), one test case per target")


# ---- progress ---------------------------------------------------------------------------
def progress_printer(args: argparse.Namespace) -> Callable[[dict], None]:
    """A ``fly_plan`` progress callback: a tqdm bar over the mission items on stderr, or
    nothing with ``--quiet`` / ``--json``. ``close()`` ends the bar."""
    state: dict = {"bar": None}
    silent = getattr(args, "quiet", False) or getattr(args, "json", False)

    def on_event(ev: dict) -> None:
        if silent:
            return
        if ev.get("event") == "vehicle":
            what = ev.get("description") or f"built-in vehicle (speed-up {ev.get('speedup')}, noise {ev.get('noise')})"
            sys.stderr.write(f"  {what} on {ev['url']}\n")
        elif ev.get("event") in ("stopping", "stalled"):
            line = f"  t={ev['t']:6.1f} s  {ev['why']}"
            (state["bar"].write(line, file=sys.stderr) if state["bar"] is not None else sys.stderr.write(line + "\n"))
        elif ev.get("event") == "reached":
            from tqdm import tqdm

            bar = state["bar"]
            if bar is None:
                bar = state["bar"] = tqdm(total=int(ev["of"]) + 1, desc="mission", unit="item", file=sys.stderr,
                                          dynamic_ncols=True, leave=True,
                                          bar_format="{desc}: {n}/{total} items |{bar}| {elapsed}{postfix}")
            bar.set_postfix_str(f"t={ev['t']:.1f} s", refresh=False)
            bar.update(max(0, min(int(ev["seq"]), bar.total) - bar.n))

    def close() -> None:
        if state["bar"] is not None:
            state["bar"].close()
            state["bar"] = None

    on_event.close = close  # type: ignore[attr-defined]
    return on_event


# ---- JUnit ------------------------------------------------------------------------------
def junit_cases_fly(rep: dict) -> list[tuple[str, str | None]]:
    """(name, failure message or None) per target ``corridor fly --strict`` checks
    (``rep["targets"]``, see ``flight.run.targets``)."""
    tg, ct, cl = rep["targets"], rep["cross_track"], rep.get("clearance") or {}
    w = rep.get("worst") or {}
    cases = []
    if "completed" in tg:
        cases.append(("mission completed", None if tg["completed"] else rep.get("end") or "not completed"))
    cases.append(("inspection points reached", None if tg["inspection_points_reached"] else
                  f"missed {rep['inspection_points_missed']}"))
    cases.append((f"max cross-track error <= {tg['max_xte_limit_m']} m", None if tg["max_xte_ok"] else
                  f"max cross-track error {ct['max_m']:.2f} m at t={w.get('t_s', 0):.1f} s on {w.get('leg_name')}"))
    if "rms_xte_ok" in tg:
        cases.append((f"RMS cross-track error <= {tg['rms_xte_limit_m']} m", None if tg["rms_xte_ok"] else
                      f"RMS cross-track error {ct['rms_m']:.2f} m"))
    if tg.get("clearance_ok") is not None:
        cases.append(("clearance above the UAV radius", None if tg["clearance_ok"] else
                      f"flown track came within {cl.get('min_m', 0):.2f} m of an obstacle at t={cl.get('t_s', 0):.1f} s"))
    return cases


def junit_cases_replay(rep: dict) -> list[tuple[str, str | None]]:
    """One case per threshold ``corridor replay`` was given (plus points reached and mission
    complete); a failing case carries the replay's own failure text."""
    th, fails = rep["thresholds"], list(rep["failures"])

    def pick(*words: str) -> str | None:
        hit = [f for f in fails if all(w in f for w in words)]
        return "; ".join(hit) or None

    cases = []
    if th.get("max_xte_m") is not None:
        cases.append((f"max cross-track error <= {th['max_xte_m']} m", pick("max cross-track error")))
    if th.get("max_xte_horizontal_m") is not None:
        cases.append((f"max horizontal cross-track error <= {th['max_xte_horizontal_m']} m", pick("horizontal")))
    if th.get("max_xte_rms_m") is not None:
        cases.append((f"RMS cross-track error <= {th['max_xte_rms_m']} m", pick("RMS")))
    if th.get("require_reached"):
        cases.append(("inspection points reached", pick("not reached")))
    if rep.get("clearance") is not None:
        cases.append(("clearance", pick("came within")))
    cases.append(("mission complete", pick("never reported reached")))
    named = {c[1] for c in cases if c[1]}
    rest = [f for f in fails if not any(f in n for n in named)]
    if rest:
        cases.append(("other checks", "; ".join(rest)))
    return cases


def write_junit(path: str | Path, suite: str, cases: list[tuple[str, str | None]], time_s: float,
                properties: dict | None = None) -> Path:
    """A JUnit XML file (the Ant/Jenkins schema every CI reads): one ``testsuite`` of ``cases``."""
    n_fail = sum(1 for _, f in cases if f)
    root = ET.Element("testsuites", name="corridor", tests=str(len(cases)), failures=str(n_fail), time=f"{time_s:.3f}")
    ts = ET.SubElement(root, "testsuite", name=suite, tests=str(len(cases)), failures=str(n_fail), errors="0",
                       skipped="0", time=f"{time_s:.3f}", timestamp=time.strftime("%Y-%m-%dT%H:%M:%S"))
    if properties:
        props = ET.SubElement(ts, "properties")
        for k, v in properties.items():
            ET.SubElement(props, "property", name=str(k), value=str(v))
    for name, failure in cases:
        tc = ET.SubElement(ts, "testcase", classname=suite, name=name, time="0")
        if failure:
            ET.SubElement(tc, "failure", message=failure[:500], type="threshold").text = failure
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(root).write(p, encoding="utf-8", xml_declaration=True)
    return p


def report_summary_properties(rep: dict) -> dict:
    ct = rep["cross_track"]
    return {"plan": rep.get("plan"), "max_xte_m": round(ct["max_m"], 4), "rms_xte_m": round(ct["rms_m"], 4),
            "mission_time_s": round(rep.get("mission_time_s") or 0.0, 2)}


# ---- flying a .plan ---------------------------------------------------------------------
#: how far a real vehicle's home may be from a .plan's planned home before flying it is refused
PLAN_HOME_TOLERANCE_M = 50.0


def fly_plan_file(path: Path, spec: str | None, profile, out: Path, progress, *, speedup: float, noise: float,
                  seed: int, stop_event=None) -> dict:
    """Fly a QGroundControl ``.plan`` with its own items (speeds, radii, holds as written) and
    report against its waypoints. The built-in vehicle starts at the file's planned home; any
    other vehicle must report a home within ``PLAN_HOME_TOLERANCE_M`` of it, because the items'
    latitudes and longitudes are flown as they are."""
    from flight.client import Timeouts, fly_mission
    from flight.errors import FlightError, FlightFileError
    from flight.files import import_plan
    from flight.geo import geodetic_to_enu
    from flight.mission import mission_from_items
    from flight.run import flight_timeout, write_report
    from flight.vehicles import BUILTIN, VehicleSpec, open_vehicle, vehicle_kind

    mf = import_plan(path)
    if mf.home is None:
        raise FlightFileError(f"{path}: no plannedHomePosition: cannot tell where the mission starts")
    mission = mission_from_items(mf.items, mf.home, profile, name=path.stem)
    options = {"home": (mf.home.lat, mf.home.lon, mf.home.alt)} if vehicle_kind(spec) == BUILTIN else None

    def checked(home, identity):  # noqa: ARG001 (fly_plan's anchor-check signature)
        d = geodetic_to_enu(mf.home, home.lat, home.lon)
        off = float((d[0] ** 2 + d[1] ** 2) ** 0.5)
        if off > PLAN_HOME_TOLERANCE_M:
            raise FlightError(f"{path}: the vehicle's home ({home.lat:.6f}, {home.lon:.6f}) is {off:.0f} m from the "
                              f"file's planned home ({mf.home.lat:.6f}, {mf.home.lon:.6f}); refusing to fly its "
                              f"waypoints from there (limit {PLAN_HOME_TOLERANCE_M:.0f} m)")
        return mission

    failure, res = None, None
    with open_vehicle(VehicleSpec(spec, speedup=speedup, noise=noise, seed=seed, options=options)) as vehicle:
        progress({"event": "vehicle", "url": vehicle.url, "kind": vehicle.kind, "speedup": speedup, "noise": noise,
                  "description": vehicle.description})
        try:
            res = fly_mission(checked, vehicle.url, params=profile.px4_params(), tlog_path=out / "flight.tlog",
                              timeouts=Timeouts(flight=flight_timeout(mission, profile)), progress=progress,
                              stop_event=stop_event, stall_s=profile.stall_s)
        except FlightError as exc:
            if getattr(exc, "track", None) is None or not len(exc.track):
                raise
            failure = exc
        finally:
            logs = vehicle.collect_logs(str(out))
    # a .plan file is flown as it is, without a map: no clearance to check (check=None)
    rep = write_report(out, mission, vehicle, logs, res=res, failure=failure, speedup=speedup, noise=noise)
    rep["flight"]["source_file"] = str(path)
    (out / "report.json").write_text(json.dumps(rep, indent=1))
    if failure is not None:
        failure.report = rep
        raise failure
    return rep
