"""What ``corridor fly`` adds for operators and CI, kept out of ``cli/fly_cmd.py``'s main flow:
a progress bar (tqdm) or ``--quiet``, JUnit XML (``--junit FILE``, also for ``corridor
replay``), and flying a QGroundControl ``.plan`` as it is (its own items and planned home)."""
from __future__ import annotations

import argparse
import json
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Callable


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
            sys.stderr.write(f"  built-in vehicle on {ev['url']} (speed-up {ev['speedup']}, noise {ev['noise']})\n")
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
    """(name, failure message or None) per target ``corridor fly --strict`` checks."""
    tg, ct, cl = rep["targets"], rep["cross_track"], rep.get("clearance") or {}
    w = rep["worst"]
    cases = [("inspection points reached", None if tg["inspection_points_reached"] else
              f"missed {rep['inspection_points_missed']}"),
             (f"max cross-track error < {tg['max_xte_limit_m']} m", None if tg["max_xte_ok"] else
              f"max cross-track error {ct['max_m']:.2f} m at t={w['t_s']:.1f} s on {w['leg_name']}")]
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
def fly_plan_file(path: Path, url: str | None, profile, out: Path, progress, *, speedup: float, noise: float,
                  seed: int) -> dict:
    """Fly a QGroundControl ``.plan`` with its own items (speeds, radii, holds as written) and
    report against its waypoints. The built-in vehicle starts at the file's planned home; a
    real vehicle flies the items where the file puts them (absolute lat/lon)."""
    from flight.client import fly_mission
    from flight.files import export_plan, import_plan
    from flight.mission import items_to_json, mission_from_items
    from flight.report import analyse, save_report_png
    from flight.run import TARGET_MAX_XTE_M, _recorded_track, flight_timeout
    from flight.client import Timeouts
    from flight.errors import FlightFileError
    from planner.result import json_safe

    mf = import_plan(path)
    if mf.home is None:
        raise FlightFileError(f"{path}: no plannedHomePosition: cannot tell where the mission starts")
    mission = mission_from_items(mf.items, mf.home, profile, name=path.stem)
    handle = None
    if url is None:
        from flight.sim import launch_vehicle

        handle = launch_vehicle(speedup=speedup, noise=noise, seed=seed, home=(mf.home.lat, mf.home.lon, mf.home.alt))
        url = handle.url
        progress({"event": "vehicle", "url": url, "builtin": True, "speedup": speedup, "noise": noise})
    tlog = out / "flight.tlog"
    try:
        res = fly_mission(lambda home: mission, url, params=profile.px4_params(), tlog_path=tlog,
                          timeouts=Timeouts(flight=flight_timeout(mission, profile)), progress=progress)
    finally:
        if handle is not None:
            handle.stop()
    track, source = _recorded_track(tlog, mission, res.track)
    track.to_csv(out / "track.csv")
    export_plan(mission, out / "mission.plan")
    (out / "mission_items.json").write_text(json.dumps({"items": items_to_json(mission.items)}, indent=1))
    analysis = analyse(track, mission)
    png = save_report_png(analysis, out / "report.png")
    rep = dict(analysis.report)
    max_xte = rep["cross_track"]["max_m"]
    rep["targets"] = {"inspection_points_reached": bool(rep["inspection_points_reached"]), "max_xte_m": max_xte,
                      "max_xte_limit_m": TARGET_MAX_XTE_M, "max_xte_ok": bool(max_xte < TARGET_MAX_XTE_M),
                      "clearance_ok": None}
    rep["targets"]["all_met"] = bool(rep["targets"]["inspection_points_reached"] and rep["targets"]["max_xte_ok"])
    rep["flight"] = {"url": url, "track_source": source, "builtin_vehicle": handle is not None, "source_file": str(path),
                     "home": mission.home.as_dict(), "wall_s": round(res.wall_s, 2), "vehicle_s": round(res.vehicle_s, 2)}
    rep["files"] = {"report": str(out / "report.json"), "track": str(out / "track.csv"), "tlog": str(tlog),
                    "mission_plan": str(out / "mission.plan"), "png": str(png)}
    rep = json_safe(rep)
    (out / "report.json").write_text(json.dumps(rep, indent=1))
    return rep
