"""Submit benchmark of the service (not a test): how long ``POST /plans`` takes to answer 202 for a
large map, and ``GET /health`` latency while such plans are submitted and start.

A real ``corridor serve`` runs in a subprocess (``service.testing.ServerProcess``, local process
pool). One client polls ``GET /health`` every ``--health-every`` seconds from before the first
submission until ``--after`` seconds after the last; another submits ``--plans`` plans of
``--scene`` (default ``corridor1km``, the 1 km sparse corridor) one after another. ``POST /plans``
validates the request against the map (points inside, connected, clear where the map has a
whole-map field) without building the legs' regions; the job builds the route problem once, on
a worker process, not in the API process (``service.plan_runner``).
Latency is measured on the client (send to parsed body), after one unmeasured request per
client (its connection and first-time imports); the load average before and after is
printed with the figures (the machine is shared).

    .venv/bin/python benchmarks/bench_plan_submit.py                     # 3 corridor1km plans
    .venv/bin/python benchmarks/bench_plan_submit.py --scene scene3 --plans 5
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
import time
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from service.testing import ServerProcess  # noqa: E402


async def _health(c: httpx.AsyncClient, every: float, stop: asyncio.Event, lat: list[float], errors: list[str]) -> None:
    while not stop.is_set():
        t0 = time.perf_counter()
        try:
            r = await c.get("/health")
            r.json()
            (lat.append(time.perf_counter() - t0) if r.status_code == 200 else errors.append(f"HTTP {r.status_code}"))
        except httpx.HTTPError as exc:
            errors.append(type(exc).__name__)
        await asyncio.sleep(every)


async def _run(srv: ServerProcess, args) -> dict:
    lat: list[float] = []
    errors: list[str] = []
    stop = asyncio.Event()
    async with httpx.AsyncClient(base_url=srv.base, headers=srv.auth, timeout=120) as hc, \
            httpx.AsyncClient(base_url=srv.base, headers=srv.auth, timeout=120) as pc:
        for c in (hc, pc):  # each client's first request (connecting, the client's first-time imports): not measured
            (await c.get("/health")).raise_for_status()
        poll = asyncio.create_task(_health(hc, args.health_every, stop, lat, errors))
        await asyncio.sleep(1.0)  # a baseline before the first submission
        posts, ids = [], []
        body = {"map_id": args.scene, "population": args.population, "iterations": args.iterations}
        for _ in range(args.plans):
            t0 = time.perf_counter()
            r = await pc.post("/plans", json=body)
            posts.append(time.perf_counter() - t0)
            if r.status_code != 202:
                raise SystemExit(f"POST /plans: HTTP {r.status_code} {r.text[:300]}")
            ids.append(r.json()["id"])
        await asyncio.sleep(args.after)
        stop.set()
        await poll
        for pid in ids:  # the plans are not the benchmark: stop them
            await pc.delete(f"/plans/{pid}")
    a = np.asarray(lat) * 1000
    return {"scene": args.scene, "plans": args.plans,
            "post_ms": [round(p * 1000, 1) for p in posts], "post_max_ms": round(max(posts) * 1000, 1),
            "health_requests": int(a.size), "health_errors": len(errors),
            "health_p50_ms": round(float(np.percentile(a, 50)), 1), "health_p99_ms": round(float(np.percentile(a, 99)), 1),
            "health_max_ms": round(float(a.max()), 1), "window_s": round(1.0 + args.after, 1) + round(sum(posts), 1)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="corridor1km")
    ap.add_argument("--plans", type=int, default=3)
    ap.add_argument("--population", type=int, default=100)
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--health-every", type=float, default=0.05, help="seconds between /health requests")
    ap.add_argument("--after", type=float, default=10.0, help="keep measuring /health this long after the last POST")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    with ServerProcess(workers=args.workers, env={"CORRIDOR_SCENES": json.dumps([args.scene])}) as srv:
        load_before = os.getloadavg()
        out = asyncio.run(_run(srv, args))
    out["load_average"] = [round(v, 2) for v in (*load_before, *os.getloadavg())]
    if args.json:
        print(json.dumps(out))
    else:
        print(f"POST /plans ({out['scene']}, {out['plans']} plans): {', '.join(f'{v:.1f}' for v in out['post_ms'])} ms "
              f"(max {out['post_max_ms']:.1f} ms)")
        print(f"GET /health over {out['window_s']:.1f} s: {out['health_requests']} requests, p50 {out['health_p50_ms']:.1f} ms, "
              f"p99 {out['health_p99_ms']:.1f} ms, max {out['health_max_ms']:.1f} ms, {out['health_errors']} errors")
        la = out["load_average"]
        print(f"load average (1, 5, 15 min) before {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}, after {la[3]:.2f} {la[4]:.2f} {la[5]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
