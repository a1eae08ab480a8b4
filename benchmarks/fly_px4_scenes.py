"""Fly the three benchmark scenes on real PX4 SITL SIH, several times each, and print the table
of the issue's targets: start, inspection points, max / RMS cross-track, flown clearance, times,
and how far the report's cross-track trace is from an independent point-to-polyline measurement.

    CORRIDOR_PX4_SITL=../shared/px4-sitl .venv/bin/python benchmarks/fly_px4_scenes.py \\
        [--scenes scene1 scene2 scene3] [--seeds 0 1 2] [--parallel 2] [--out DIR] [--record] \\
        [--gps off [--odometry map|odometry|FILE.json]] [--accept-places SCENE:SEG,SEG|SCENE:all ...]

Each flight plans the scene as ``corridor fly SCENE`` does (planner seed = the flight's seed),
then runs ``corridor fly PATH.json --vehicle px4-sitl`` in its own process (a fresh PX4 per
flight, its own instance and ports, ``--parallel`` at a time; real time, 2-4 min a flight).
``--gps off`` flies GPS-denied on the simulated LiDAR localisation (``--odometry``, default the
map-based model). ``--accept-places scene3:all`` is the operator's explicit acceptance of the
low-clearance places the clearance gate refuses in that scene's plan (``corridor fly
--accept-places``); without it such a flight is refused and its row says so.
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


def fly(scene: str, seed: int, out: Path, extra: list[str] | None = None, tries: int = 1) -> dict:
    """One flight: plan, then ``corridor fly`` in its own process with ``extra`` options; a
    flight that ends before the vehicle flew (no report: a parameter or upload timeout on a
    loaded machine) is started again, up to ``tries`` starts, and the row says how many."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "path.json").write_text(json.dumps(plan_scene(scene, seed)))
    rep_file = out / "report.json"
    errors: list[str] = []
    t0 = time.monotonic()
    for _ in range(tries):
        proc = subprocess.run([sys.executable, "-m", "cli.main", "fly", str(out / "path.json"), "--vehicle",
                               "px4-sitl", "--out", str(out), "--json", *(extra or [])], cwd=ROOT, capture_output=True,
                              text=True)
        if rep_file.exists():
            break
        errors.append((proc.stderr.strip().splitlines() or ["no report"])[-1])
    row = {"scene": scene, "seed": seed, "dir": str(out), "wall_s": time.monotonic() - t0, "exit": proc.returncode,
           "options": list(extra or []), "starts": len(errors) + rep_file.exists(), "start_errors": errors}
    if not rep_file.exists():
        row["error"] = errors[-1]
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


def table(rows: list[dict]) -> str:
    head = ("| scene | seed | start | points reached | max XTE (m) | RMS XTE (m) | min clearance (m) | true max XTE (m) "
            "| true RMS XTE (m) | true min clearance (m) | estimator error RMS / max east, north, up (m) | mission (s) | "
            "flight (s) | trace vs point-to-polyline (m) | targets |")
    lines = [head, "|---|---:|---|---|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---|"]
    for r in rows:
        rep = r.get("report")
        if rep is None:
            lines.append(f"| {r['scene']} | {r['seed']} | FAILED: {r.get('error')} | | | | | | | | | | | | |")
            continue
        ct, cl, tg = rep["cross_track"], rep.get("clearance") or {}, rep["targets"]
        start = "ok" if rep["flight"].get("mission_mode_attempts") else "refused"
        pts = "all" if rep["inspection_points_reached"] else f"missed {rep['inspection_points_missed']}"
        lines.append(f"| {r['scene']} | {r['seed']} | {start} ({r.get('starts', 1)} starts, "
                     f"{rep['flight'].get('mission_mode_attempts')} tries, "
                     f"{(rep['flight'].get('start') or {}).get('arm_attempts')} arm) | "
                     f"{pts} | {ct['max_m']:.2f} | {ct['rms_m']:.2f} | {cl.get('min_m', float('nan')):.2f} | "
                     f"{_truth_cells(rep)} | "
                     f"{rep['mission_time_s']:.0f} | {rep['flight_time_s']:.0f} | "
                     f"{r['independent']['max_abs_diff_m']:.3f} | {'met' if tg['all_met'] else 'MISSED'}"
                     f"{'' if rep['completed'] else ' (' + rep['end'][:60] + ')'} |")
    met = sum(1 for r in rows if r.get("report") and r["report"]["targets"]["all_met"])
    started = sum(1 for r in rows if r.get("report") and r["report"]["flight"].get("mission_mode_attempts"))
    lines.append("")
    lines.append(f"{started}/{len(rows)} started, {sum(1 for r in rows if r.get('report', {}).get('completed'))}/"
                 f"{len(rows)} finished, targets met in {met}/{len(rows)} "
                 "(max XTE <= 0.6 m, RMS <= 0.3 m, every point reached, clearance > UAV radius 0.25 m)")
    return "\n".join(lines)


def flight_options(scene: str, args) -> list[str]:
    """The ``corridor fly`` options of one scene's flights: position source, operator acceptance."""
    opts = ["--gps", args.gps] + (["--odometry", args.odometry] if args.gps == "off" and args.odometry else [])
    for item in args.accept_places or []:
        name, _, places = item.partition(":")
        if name == scene and places:
            opts += ["--accept-places", places]
    return opts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", nargs="+", default=["scene1", "scene2", "scene3"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--parallel", type=int, default=2, help="PX4 instances at a time (each about half a core)")
    ap.add_argument("--out", default="out/px4-scenes")
    ap.add_argument("--gps", choices=("on", "off"), default="on", help="off: GPS-denied on the simulated localisation")
    ap.add_argument("--odometry", default=None, help="with --gps off: map|odometry|FILE.json (default map)")
    ap.add_argument("--accept-places", nargs="*", metavar="SCENE:SEG,SEG|SCENE:all",
                    help="the operator's acceptance of a scene's low-clearance places (corridor fly --accept-places)")
    ap.add_argument("--tries", type=int, default=1, help="starts of a flight that ended before the vehicle flew")
    ap.add_argument("--record", action="store_true", help=f"keep the flights under {RECORD_DIR.relative_to(ROOT)}")
    args = ap.parse_args(argv)
    if not os.environ.get("CORRIDOR_PX4_SITL"):
        ap.error("set CORRIDOR_PX4_SITL to a PX4 SITL build folder")
    jobs = [(s, k) for s in args.scenes for k in args.seeds]
    with ThreadPoolExecutor(args.parallel) as pool:
        rows = list(pool.map(lambda j: fly(j[0], j[1], Path(args.out) / f"{j[0]}-seed{j[1]}",
                                           flight_options(j[0], args), args.tries), jobs))
    if args.record:
        for r in rows:
            if r.get("report"):
                record(r)
    print(table(rows))
    (Path(args.out) / "table.md").write_text(table(rows) + "\n")
    return 0 if all(r.get("report") and r["report"]["targets"]["all_met"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
