"""Compare the built-in vehicle with the real PX4 SITL (SIH) recordings and print the figures.

For every recorded mission but ``zigzag_1p5_repeat`` (the second, noisier run of zigzag_1p5),
fly its exact items (``mission_items.json``) on the built-in vehicle:

* ``client``: through the MAVSDK client (the code that flies PX4), noise off, speed-up 20;
* ``offline``: on the model directly (same physics, 50 Hz samples), noise off;
* ``noisy``: on the model with SIH-like noise (level 1), seeds 0.. (mean; the duration range
  is printed below the table). zigzag_1p5 and stairs_1p0 (0.3 m acceptance radius) have their
  duration target on this row: their timing is set by PX4's noise (``flight.sim.calibration``).

Figures (definitions in ``flight.sim.calibration``): distance of every sample of our track to
PX4's track (progress-aware; median / p95 / max), mission duration (arming to the last
waypoint reached) vs PX4's, per-waypoint closest approach vs PX4's (median and max absolute
difference, and the fraction of waypoints within 0.25 m). Targets: median <= 0.25 m and p95
<= 0.6 m at <= 2 m/s (0.5 / 1.2 m at 5 m/s), duration within 15 %, closest approach within
0.25 m.

The corridor flights (``missions/flights/px4-sih/corridor/<scene>-seed<k>``: the project's own
scene missions flown on PX4 SIH with the final profile, ``corridor fly --vehicle px4-sitl``)
are flown ``client`` and ``offline`` with the parameters the flight set (tight gains,
``MIS_TAKEOFF_ALT``); also printed: the takeoff altitude and how the mission start went.

    .venv/bin/python benchmarks/compare_sim_px4.py [--seeds 8] [--no-client] [--json] [--only NAME ...]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from flight.sim.calibration import (  # noqa: E402
    CALIBRATION_FLIGHTS,
    NOISY_SEEDS,
    compare,
    corridor_flights,
    fly_offline,
    fly_through_client,
    limits_for,
    load_recording,
    passes,
    with_start,
)


def ca_stats(fig: dict) -> dict:
    o, p = fig["closest_approach_ours_m"], fig["closest_approach_px4_m"]
    d = np.array([abs(o[k] - p[k]) for k in o])
    return {"ca_median_diff_m": float(np.median(d)), "ca_max_diff_m": float(d.max()),
            "ca_within_0p25": float(np.mean(d <= 0.25)), "ca_mean_signed_m": float(np.mean([o[k] - p[k] for k in o]))}


def row(name: str, mode: str, fig: dict, rec) -> dict:
    med, p95 = limits_for(rec)
    r = {"flight": name, "mode": mode, "median_m": fig["track_distance_median_m"], "p95_m": fig["track_distance_p95_m"],
         "max_m": fig["track_distance_max_m"], "duration_s": fig["duration_s"], "px4_duration_s": fig["px4_duration_s"],
         "duration_diff_pct": 100.0 * (fig["duration_s"] - fig["px4_duration_s"]) / fig["px4_duration_s"],
         "limits": [med, p95], "misses": passes(fig, rec)}
    r.update(ca_stats(fig))
    for k in ("takeoff_alt_m", "px4_takeoff_alt_m", "start_refusal", "px4_start_refusal", "mission_mode_attempts",
              "px4_mission_mode_attempts"):
        if k in fig:
            r[k] = fig[k]
    return r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=len(NOISY_SEEDS), help="noisy runs per flight (0: skip)")
    ap.add_argument("--no-client", action="store_true", help="skip the flights through MAVSDK")
    ap.add_argument("--speedup", type=float, default=20.0)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--only", nargs="*", help="flights to compare (default: the four missions and every corridor flight)")
    args = ap.parse_args(argv)
    rows = []
    for name in args.only or (CALIBRATION_FLIGHTS + corridor_flights()):
        rec = load_recording(name)
        if not args.no_client:
            t0 = time.time()
            t, p, s, r, lt, res = fly_through_client(rec, speedup=args.speedup)
            fig = compare(t, p, s, r, lt, rec)
            fig = fig if name in CALIBRATION_FLIGHTS else with_start(fig, res, rec)
            rows.append(row(name, "client", fig, rec) | {"wall_s": time.time() - t0})
        t, p, s, r, lt = fly_offline(rec)
        rows.append(row(name, "offline", compare(t, p, s, r, lt, rec), rec))
        noisy = []
        for seed in range(args.seeds if name in CALIBRATION_FLIGHTS else 0):
            t, p, s, r, lt = fly_offline(rec, noise_level=1.0, seed=seed)
            noisy.append(row(name, "noisy", compare(t, p, s, r, lt, rec), rec))
        if noisy:
            agg = {k: float(np.mean([n[k] for n in noisy])) for k in noisy[0] if isinstance(noisy[0][k], float)}
            agg.update({"flight": name, "mode": f"noisy x{len(noisy)}", "limits": noisy[0]["limits"],
                        "duration_range_s": [min(n["duration_s"] for n in noisy), max(n["duration_s"] for n in noisy)],
                        "misses": sorted({m.split(" ")[0] for n in noisy for m in n["misses"]})})
            rows.append(agg)
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    hdr = (f"{'flight':24s} {'mode':10s} {'median':>7s} {'p95':>6s} {'max':>6s} {'limits':>10s} {'dur s':>7s} "
           f"{'PX4 s':>7s} {'diff':>7s} {'CA med':>7s} {'CA max':>7s} {'CA<=.25':>8s} {'TO m':>5s} {'PX4 TO':>6s}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        lim = f"{r['limits'][0]:.2f}/{r['limits'][1]:.1f}"
        to = (f"{r['takeoff_alt_m']:5.2f} {r['px4_takeoff_alt_m']:6.2f}" if "px4_takeoff_alt_m" in r
              and "takeoff_alt_m" in r else "")
        print(f"{r['flight']:24s} {r['mode']:10s} {r['median_m']:7.3f} {r['p95_m']:6.3f} {r['max_m']:6.2f} {lim:>10s} "
              f"{r['duration_s']:7.1f} {r['px4_duration_s']:7.1f} {r['duration_diff_pct']:+6.1f}% "
              f"{r['ca_median_diff_m']:7.3f} {r['ca_max_diff_m']:7.3f} {100 * r['ca_within_0p25']:7.0f}% {to}")
    print()
    print("median/p95/max: distance (m) of our samples to PX4's track; dur: arming -> last waypoint reached;")
    print("CA: |our closest approach - PX4's| per waypoint (m). Targets: median/p95 <= limits, |diff| <= 15 %, CA <= 0.25 m.")
    print("TO: altitude above home (m) when the takeoff is reported reached, ours / PX4's (target: within 0.2 m).")
    for r in rows:
        if r["mode"] == "client" and "px4_start_refusal" in r:
            same = r["start_refusal"] == r["px4_start_refusal"]
            print(f"  {r['flight']} start: ours {r['start_refusal'] or 'accepted'} ({r['mission_mode_attempts']} attempt(s)), "
                  f"PX4 {r['px4_start_refusal'] or 'accepted'} ({r['px4_mission_mode_attempts']} attempt(s)): "
                  f"{'same' if same else 'DIFFERENT'}")
    for r in rows:
        if r["mode"] == "client" and r["misses"]:
            print(f"  {r['flight']} (client) misses: " + "; ".join(r["misses"]))
    for r in rows:
        if r["mode"].startswith("noisy"):
            lo, hi = r["duration_range_s"]
            ok = abs(r["duration_diff_pct"]) <= 15.0
            print(f"  {r['flight']} noisy mean duration {r['duration_s']:.1f} s vs PX4 {r['px4_duration_s']:.1f} s "
                  f"({r['duration_diff_pct']:+.1f} %, {'within' if ok else 'NOT within'} 15 %), range {lo:.1f}-{hi:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
