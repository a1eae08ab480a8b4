"""``corridor replay FLIGHT.tlog --plan PATH.json [--max-xte 0.5]``: recompute the tracking report
of a recorded flight (ours, PX4's or a GCS's tlog) and exit 1 when a threshold is missed, saying
where the worst excursion was (2 on errors, as every command)."""
from __future__ import annotations

import argparse
import json
import time

from cli import fly_extras
from cli.common import add_common, emit


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="recompute a recorded flight's tracking report and check thresholds")
    p.add_argument("tlog", help="the flight's .tlog")
    p.add_argument("--plan", required=True,
                   help="what was flown: path.json, a QGC .plan, or the PX4 recordings' mission_items.json / mission.json")
    p.add_argument("--map", metavar="SCENE|FILE", help="map for the floor and the clearance (default: the plan's scene)")
    p.add_argument("--max-xte", type=float, help="fail when the max cross-track error (m, 3-D) exceeds this")
    p.add_argument("--max-xte-rms", type=float, help="fail when the RMS cross-track error (m) exceeds this")
    p.add_argument("--max-xte-horizontal", type=float, help="fail when the max horizontal cross-track error exceeds this")
    p.add_argument("--min-clearance", type=float,
                   help="fail when the flown track comes closer to an obstacle (default: the plan's UAV radius)")
    p.add_argument("--allow-missed", action="store_true", help="do not fail when an inspection point was not reached")
    p.add_argument("--summary-mode", action="store_true",
                   help="plain nearest-segment distances (summary.json's definition) instead of progress-aware matching")
    p.add_argument("--profile", metavar="FILE.json", help="flight profile the plan was flown with (JSON object)")
    p.add_argument("--ulog", metavar="FILE.ulg",
                   help="the flight's PX4 ULog (px4.ulg beside a PX4 SITL flight's tlog): the estimator error from "
                        "PX4's own estimate and truth, as `corridor fly` reports it")
    fly_extras.add_options(p, progress=False)
    add_common(p)
    p.set_defaults(func=replay_cmd)


def replay_cmd(args: argparse.Namespace) -> int:
    from flight.errors import FlightFileError
    from flight.profile import Profile
    from flight.replay import Thresholds, replay_tlog

    profile = None
    if args.profile:
        try:
            with open(args.profile) as fh:
                profile = Profile.from_json(json.load(fh))
        except (OSError, json.JSONDecodeError) as exc:
            raise FlightFileError(f"cannot read profile {args.profile}: {exc}") from exc
    t0 = time.time()
    th = Thresholds(max_xte=args.max_xte, max_xte_rms=args.max_xte_rms, max_xte_horizontal=args.max_xte_horizontal,
                    min_clearance=args.min_clearance, require_reached=not args.allow_missed)
    res = replay_tlog(args.tlog, args.plan, corridor_map=args.map, profile=profile, thresholds=th,
                      mode="summary" if args.summary_mode else "progress", out_dir=args.out, ulog=args.ulog)
    rep = dict(res.report)
    rep["files"] = res.files
    emit(args, rep, human)
    if args.junit:
        fly_extras.write_junit(args.junit, f"corridor replay {args.tlog}", fly_extras.junit_cases_replay(rep), time.time() - t0,
                               fly_extras.report_summary_properties(rep))
    return 0 if res.passed else 1


def human(r: dict) -> str:
    ct, w = r["cross_track"], r["worst"]
    lines = [f"replay of {r['source']['tlog']} against {r['plan']} ({r['mode']} matching)",
             f"  mission window {r['window']['t_start_s']:.1f}-{r['window']['t_end_s']:.1f} s, {r['window']['samples']} samples",
             f"  cross-track 3-D max {ct['max_m']:.2f} m, RMS {ct['rms_m']:.2f} m, p95 {ct['p95_m']:.2f} m; "
             f"horizontal max {ct['horizontal']['max_m']:.2f} m",
             f"  worst at t={w['t_s']:.1f} s on leg {w['leg']} ({w['leg_name']}), position "
             f"({', '.join(f'{v:.2f}' for v in w['position_map'])})",
             f"  PX4 test metric (distance to active segment's line) max {r['px4_metric']['max_m']:.2f} m",
             f"  flight {r['flight_time_s']:.1f} s, mission {r['mission_time_s']:.1f} s, flown {r['flown_length_m']:.1f} m "
             f"(planned {r['planned_length_m']:.1f} m)"]
    reached = sum(1 for x in r["waypoints"] if x["within_acceptance"])
    lines.append(f"  waypoints within acceptance: {reached}/{len(r['waypoints'])}")
    if r.get("clearance"):
        c = r["clearance"]
        lines.append(f"  min clearance of the flown track {c['min_m']:.2f} m at t={c['t_s']:.1f} s"
                     + (f" (UAV radius {c['uav_radius_m']} m)" if c.get("uav_radius_m") is not None else ""))
    for k in ("report", "png"):
        if r.get("files", {}).get(k):
            lines.append(f"  {k}: {r['files'][k]}")
    lines.append("PASS" if r["passed"] else "FAIL:\n  - " + "\n  - ".join(r["failures"]))
    return "\n".join(lines)
