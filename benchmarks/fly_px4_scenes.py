"""Fly the three benchmark scenes on real PX4 SITL SIH, several times each, and print the table
of the issue's targets: start, inspection points, max / RMS cross-track, flown clearance, times,
and how far the report's cross-track trace is from an independent point-to-polyline measurement.

    CORRIDOR_PX4_SITL=../shared/px4-sitl .venv/bin/python benchmarks/fly_px4_scenes.py \\
        [--scenes scene1 scene2 scene3] [--seeds 0 1 2] [--parallel 2] [--out DIR] [--record] \\
        [--accept none|narrow|all] [--gps off [--odometry map|odometry|FILE.json]] [--tries N]

Each flight plans the scene as ``corridor fly SCENE`` does (planner seed = the flight's seed),
then runs ``corridor fly PATH.json --vehicle px4-sitl`` in its own process (a fresh PX4 per
flight, its own instance and ports, ``--parallel`` at a time; real time, 2-4 min a flight).
``--gps off`` flies GPS-denied on the simulated LiDAR localisation (``--odometry``, default the
map-based model); ``--tries`` starts a flight again that ended before the vehicle flew.
``--record`` keeps each flight (tlog gzipped, items, plan, report, PX4 console log; not the ULog)
under ``missions/flights/px4-sih/corridor/<scene>-seed<k>/``, which the replay tests use.
"""
from __future__ import annotations

import argparse
import gzip
import json
import os
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
RECORD_DIR = ROOT / "missions" / "flights" / "px4-sih" / "corridor"
KEEP = ("flight.tlog", "mission_items.json", "path.json", "report.json", "px4.log", "mission.plan")


def plan_scene(scene: str, seed: int) -> dict:
    from cli.fly_cmd import _plan_scene

    return _plan_scene(scene, argparse.Namespace(population=60, iterations=60, waypoints=8, seed=seed))


def fly(scene: str, seed: int, out: Path, accept: str = "none", extra: list[str] | None = None,
        tries: int = 1) -> dict:
    """Plan and fly one scene; ``accept`` is the operator's answer to a clearance refusal (exit 3):
    ``none`` keeps the refusal, ``narrow`` accepts the places where the corridor has no room for
    UAV radius + tracking margin, ``all`` accepts every listed place. ``extra``: more ``corridor
    fly`` options (``--gps off``). A flight that ended before the vehicle flew (no report: a
    parameter or upload timeout on a loaded machine) is started again, up to ``tries`` starts."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "path.json").write_text(json.dumps(plan_scene(scene, seed)))
    t0 = time.monotonic()
    cmd = [sys.executable, "-m", "cli.main", "fly", str(out / "path.json"), "--vehicle", "px4-sitl",
           "--out", str(out), "--json", *(extra or [])]
    starts: list[str] = []
    for _ in range(max(tries, 1)):
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        accepted: list[dict] = []
        if proc.returncode == 3 and accept != "none":
            places = json.loads(proc.stdout.strip().splitlines()[-1])["places"]
            accepted = [p for p in places if accept == "all" or p["narrow"]]
            if accepted:
                segs = ",".join(str(p["segment"]) for p in accepted)
                proc = subprocess.run(cmd + ["--accept-places", segs], cwd=ROOT, capture_output=True, text=True)
        if proc.returncode == 3 or (out / "report.json").exists():
            break
        starts.append((proc.stderr.strip().splitlines() or ["no report"])[-1])
    row = {"scene": scene, "seed": seed, "dir": str(out), "wall_s": time.monotonic() - t0, "exit": proc.returncode,
           "accepted": accepted, "options": list(extra or []), "failed_starts": starts}
    if proc.returncode == 3:
        row["error"] = f"refused by the clearance gate: {json.loads(proc.stdout.strip().splitlines()[-1])['detail']}"
        return row
    rep_file = out / "report.json"
    if not rep_file.exists():
        row["error"] = (proc.stderr.strip().splitlines() or ["no report"])[-1]
        return row
    rep = json.loads(rep_file.read_text())
    row.update(report=rep, independent=independent_check(out))
    if proc.returncode != 0:
        row["error"] = (proc.stderr.strip().splitlines() or [rep.get("end", "")])[-1]
    return row


def independent_check(out: Path) -> dict:
    """Replay the flight's tlog and compare the report's cross-track trace with the plain
    distance of every sample to the planned polyline (both in the vehicle's local frame)."""
    from flight.replay import replay_tlog
    from flight.report import segment_distances

    r = replay_tlog(out / "flight.tlog", out / "path.json")
    a = r.analysis
    track = r.flight.track
    win = track.mask("takeoff", "mission")
    pts = r.mission.local_to_map(track.pos[win], home=track.home)
    V = a.planned_map
    plain = segment_distances(pts, V[:-1], V[1:]).min(axis=1)
    return {"max_abs_diff_m": float(np.max(np.abs(plain - a.xte))), "plain_max_m": float(plain.max()),
            "plain_rms_m": float(np.sqrt(np.mean(plain ** 2)))}


def record(row: dict) -> None:
    src = Path(row["dir"])
    dst = RECORD_DIR / f"{row['scene']}-seed{row['seed']}"
    shutil.rmtree(dst, ignore_errors=True)
    dst.mkdir(parents=True)
    for name in KEEP:
        if (src / name).exists():
            if name == "flight.tlog":
                with open(src / name, "rb") as f, gzip.open(dst / "flight.tlog.gz", "wb", compresslevel=9) as g:
                    shutil.copyfileobj(f, g)
            else:
                shutil.copy2(src / name, dst / name)


def _truth_cells(rep: dict) -> str:
    """The true track's max / RMS cross-track and clearance, and the estimator error RMS / max per
    axis (``flight.truth.estimator_error``, the report's one definition)."""
    t = rep.get("truth") or {}
    if not t.get("available"):
        return "n/a | n/a | n/a | n/a"
    ct, cl, err = t["cross_track"], t.get("clearance") or {}, t["estimator_error"]
    axes = ", ".join(f"{err[ax]['rms_m']:.3f} / {err[ax]['max_m']:.3f}" for ax in ("east", "north", "up"))
    return f"{ct['max_m']:.2f} | {ct['rms_m']:.2f} | {cl.get('min_m', float('nan')):.2f} | {axes}"


UAV_RADIUS = 0.25
MAX_XTE, RMS_XTE = 0.5, 0.25


def issue_targets(rep: dict) -> list[str]:
    """The safe-flights issue's targets, on the estimated and on the true track: every point
    reached, max XTE <= 0.5 m, RMS <= 0.25 m, flown clearance >= UAV radius. Returns what missed."""
    miss = []
    if not rep.get("completed"):
        miss.append("not completed")
    if not rep.get("inspection_points_reached"):
        miss.append("points missed")
    tracks = [("est", rep["cross_track"], rep.get("clearance") or {})]
    t = rep.get("truth") or {}
    if t.get("available"):
        tracks.append(("true", t["cross_track"], t.get("clearance") or {}))
    else:
        miss.append("no truth")
    for name, ct, cl in tracks:
        if ct["max_m"] > MAX_XTE:
            miss.append(f"{name} max XTE")
        if ct["rms_m"] > RMS_XTE:
            miss.append(f"{name} RMS XTE")
        if cl.get("min_m", 0.0) < UAV_RADIUS:
            miss.append(f"{name} clearance")
    return miss


def table(rows: list[dict]) -> str:
    head = ("| scene | seed | start | points reached | max XTE (m) | RMS XTE (m) | min clearance (m) | true max XTE (m) "
            "| true RMS XTE (m) | true min clearance (m) | estimator error RMS / max east, north, up (m) | mission (s) | "
            "flight (s) | PX4 clock, slowest 10 s | trace vs point-to-polyline (m) | accepted places | targets |")
    lines = [head, "|---|---:|---|---|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---|---|"]
    for r in rows:
        rep = r.get("report")
        if rep is None:
            lines.append(f"| {r['scene']} | {r['seed']} | FAILED: {r.get('error')} | | | | | | | | | | | | | | |")
            continue
        ct, cl = rep["cross_track"], rep.get("clearance") or {}
        start = "ok" if rep["flight"].get("mission_mode_attempts") else "refused"
        pts = "all" if rep["inspection_points_reached"] else f"missed {rep['inspection_points_missed']}"
        lines.append(f"| {r['scene']} | {r['seed']} | {start} ({len(r.get('failed_starts') or []) + 1} starts, "
                     f"{rep['flight'].get('mission_mode_attempts')} tries, "
                     f"{(rep['flight'].get('start') or {}).get('arm_attempts')} arm) | "
                     f"{pts} | {ct['max_m']:.2f} | {ct['rms_m']:.2f} | {cl.get('min_m', float('nan')):.2f} | "
                     f"{_truth_cells(rep)} | "
                     f"{rep['mission_time_s']:.0f} | {rep['flight_time_s']:.0f} | {_clock_cell(rep)} | "
                     f"{r['independent']['max_abs_diff_m']:.3f} | {_accepted_cell(r)} | "
                     f"{'met' if not issue_targets(rep) else 'MISSED: ' + ', '.join(issue_targets(rep))}"
                     f"{'' if rep['completed'] else ' (' + rep['end'][:60] + ')'} |")
    met = sum(1 for r in rows if r.get("report") and not issue_targets(r["report"]))
    started = sum(1 for r in rows if r.get("report") and r["report"]["flight"].get("mission_mode_attempts"))
    lines.append("")
    lines.append(f"{started}/{len(rows)} started, {sum(1 for r in rows if r.get('report', {}).get('completed'))}/"
                 f"{len(rows)} finished, targets met in {met}/{len(rows)} "
                 f"(estimated and true track: max XTE <= {MAX_XTE} m, RMS <= {RMS_XTE} m, flown clearance >= "
                 f"UAV radius {UAV_RADIUS} m; every point reached)")
    return "\n".join(lines)


def _clock_cell(rep: dict) -> str:
    rate = rep["flight"].get("clock_rate_min_10s")
    return "n/a" if rate is None else f"{rate:.2f}x"


def _accepted_cell(row: dict) -> str:
    acc = row.get("accepted") or []
    if not acc:
        return "none"
    return (f"{len(acc)} ({sum(1 for p in acc if p['narrow'])} narrow), "
            f"min {min(p['clearance_m'] for p in acc):.2f} m")


def flight_options(args) -> list[str]:
    """The position source of every flight (``corridor fly --gps / --odometry``)."""
    return ["--gps", args.gps] + (["--odometry", args.odometry] if args.gps == "off" and args.odometry else [])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", nargs="+", default=["scene1", "scene2", "scene3"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--parallel", type=int, default=2, help="PX4 instances at a time (each about half a core)")
    ap.add_argument("--out", default="out/px4-scenes")
    ap.add_argument("--accept", choices=("none", "narrow", "all"), default="none",
                    help="the operator's answer to a clearance refusal: keep it (default), accept the places "
                         "where the corridor has no room, or every listed place")
    ap.add_argument("--gps", choices=("on", "off"), default="on", help="off: GPS-denied on the simulated localisation")
    ap.add_argument("--odometry", default=None, help="with --gps off: map|odometry|FILE.json (default map)")
    ap.add_argument("--tries", type=int, default=1, help="starts of a flight that ended before the vehicle flew")
    ap.add_argument("--record", action="store_true", help=f"keep the flights under {RECORD_DIR.relative_to(ROOT)}")
    args = ap.parse_args(argv)
    if not os.environ.get("CORRIDOR_PX4_SITL"):
        ap.error("set CORRIDOR_PX4_SITL to a PX4 SITL build folder")
    jobs = [(s, k) for s in args.scenes for k in args.seeds]
    with ThreadPoolExecutor(args.parallel) as pool:
        rows = list(pool.map(lambda j: fly(j[0], j[1], Path(args.out) / f"{j[0]}-seed{j[1]}", args.accept,
                                           flight_options(args), args.tries), jobs))
    if args.record:
        for r in rows:
            if r.get("report"):
                record(r)
    print(table(rows))
    (Path(args.out) / "table.md").write_text(table(rows) + "\n")
    return 0 if all(r.get("report") and not issue_targets(r["report"]) for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
