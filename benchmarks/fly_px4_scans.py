"""Fly scan-like corridors (mapping.scan_corridors) on PX4 SIH through the REST API, as an
operator's page does: upload the PLY, plan, fly on ``px4-sitl``, read the report.

    CORRIDOR_PX4_SITL=/work/shared/px4-sitl .venv/bin/python benchmarks/fly_px4_scans.py \
        [--corridors bent-round,sloped-horseshoe] [--seed 0] [--safety-distance 0.6] [--out out/px4-scans] \
        [--gps off]

Prints one line per corridor: places the plan left below UAV radius + tracking margin (accepted
explicitly if any, and said so), points reached, max / RMS cross-track, flown clearance, targets,
and the same figures for the true track (SIH's ground truth) with the estimator error per axis.
``--gps off`` flies GPS-denied on the simulated LiDAR localisation (``"gps": "off"``).
Writes each flight's report to ``--out``. A real server process on 127.0.0.1, a fresh PX4 per flight.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mapping.scan_corridors import make_scan_corridor  # noqa: E402
from service.testing import ServerProcess  # noqa: E402


def fly_one(http, server, name: str, seed: int, l: float, out: Path, gps: str = "on") -> dict:
    c = make_scan_corridor(name, seed)
    with tempfile.TemporaryDirectory() as d:
        ply = c.save_ply(Path(d) / f"{name}.ply")
        r = http.post("/maps", files={"file": (ply.name, ply.read_bytes())}, data={"resolution": "0.1"})
    r.raise_for_status()
    m = r.json()
    body = {"map_id": m["id"], "start": c.start.tolist(), "inspection_points": c.inspection_points.tolist(),
            "end": c.end.tolist(), "safety_distance": l, "uav_radius": c.uav_radius, "seed": seed,
            "population": 40, "iterations": 60, "waypoints": 8}
    r = http.post("/plans", json=body)
    r.raise_for_status()
    plan = server.wait_plan(r.json()["id"], timeout=1800)
    if plan["status"] != "done":
        return {"corridor": name, "error": f"plan {plan['status']}: {plan.get('error')}"}
    req = {"plan_id": plan["id"], "vehicle": "px4-sitl", "gps": gps}
    r = http.post("/flights", json=req)
    accepted = []
    if r.status_code == 409 and "places" in r.json():
        accepted = [p["segment"] for p in r.json()["places"]]
        r = http.post("/flights", json={**req, "accept_places": accepted})
    r.raise_for_status()
    fid = r.json()["id"]
    while (f := http.get(f"/flights/{fid}").json())["status"] in ("queued", "running"):
        time.sleep(2.0)
    rep = f.get("report") or {}
    (out / f"{name}-seed{seed}.json").write_text(json.dumps({"flight": f, "plan_min_clearance":
                                                             plan["result"]["breakdown"].get("min_clearance")}, indent=1))
    ct, cl = rep.get("cross_track") or {}, rep.get("clearance") or {}
    return {"corridor": name, "seed": seed, "status": f["status"], "error": f.get("error"),
            "dust_removed": m.get("dust_points_removed"),
            "plan_min_clearance_m": plan["result"]["breakdown"].get("min_clearance"),
            "accepted_places": accepted, "points_reached": rep.get("inspection_points_reached"),
            "max_xte_m": ct.get("max_m"), "rms_xte_m": ct.get("rms_m"), "flown_clearance_m": cl.get("min_m"),
            "targets": (rep.get("targets") or {}).get("all_met"), "gps": gps, **_true_figures(rep)}


def _true_figures(rep: dict) -> dict:
    """The true track's figures and the estimator error RMS / max per axis (the report's ``truth``)."""
    t = rep.get("truth") or {}
    if not t.get("available"):
        return {"truth": t.get("why")}
    err = t["estimator_error"]
    return {"true_max_xte_m": t["cross_track"]["max_m"], "true_rms_xte_m": t["cross_track"]["rms_m"],
            "true_clearance_m": (t.get("clearance") or {}).get("min_m"),
            "estimator_error_rms_max_m": {ax: [err[ax]["rms_m"], err[ax]["max_m"]] for ax in ("east", "north", "up")}}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--corridors", default="bent-round,sloped-horseshoe")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--safety-distance", type=float, default=0.6)
    ap.add_argument("--out", default="out/px4-scans")
    ap.add_argument("--gps", choices=("on", "off"), default="on", help="off: GPS-denied on the simulated localisation")
    a = ap.parse_args()
    if not os.environ.get("CORRIDOR_PX4_SITL"):
        sys.exit("set CORRIDOR_PX4_SITL to the PX4 build folder")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as data, ServerProcess(data, workers=1) as s, s.client(timeout=600) as http:
        for name in a.corridors.split(","):
            row = fly_one(http, s, name, a.seed, a.safety_distance, out, a.gps)
            rows.append(row)
            print(json.dumps(row), flush=True)
    return 0 if all(r.get("targets") for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
