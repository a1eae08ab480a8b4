"""Load benchmark of the service (not a test): latency of ``GET /plans/{id}`` while every worker
plans, and plans finished per minute.

A real ``corridor serve`` runs in a subprocess (``service.testing.ServerProcess``, local process
pool). The benchmark keeps the plan queue non-empty (so every worker is busy all the time) with
scene-1 plans, and runs ``--clients`` concurrent clients in this process (asyncio + httpx, one
connection each) that poll ``GET /plans/{id}`` of random plans (queued, running and done ones),
each waiting ``--think`` seconds (default 0.1: every client polls at up to 10 Hz, faster than an
operator UI or a CI job needs) between a response and its next request. ``--think 0`` is the
saturation test: clients send back to back and the figure that matters is the throughput.
Latency is measured on the client, from sending the request to having parsed the JSON body, so
it includes the client's own overhead on this machine's 2 cores (which it shares with the
server and its busy workers).

    .venv/bin/python benchmarks/bench_service_load.py                     # 20 clients at 10 Hz, 60 s
    .venv/bin/python benchmarks/bench_service_load.py --think 0           # saturation
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import sys
import time
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from service.testing import ServerProcess  # noqa: E402


async def _poller(c: httpx.AsyncClient, ids: list[str], stop_at: float, think: float, lat: list[float],
                  errors: list[str], rng: random.Random) -> None:
    try:
        while time.perf_counter() < stop_at:
            pid = rng.choice(ids)
            t0 = time.perf_counter()
            try:
                r = await c.get(f"/plans/{pid}")
                r.json()
                dt = time.perf_counter() - t0
                if r.status_code == 200:
                    lat.append(dt)
                else:
                    errors.append(f"HTTP {r.status_code}")
            except httpx.HTTPError as exc:
                errors.append(type(exc).__name__)
            if think:
                await asyncio.sleep(think)
    finally:
        await c.aclose()


async def _feeder(srv: ServerProcess, body: dict, ids: list[str], backlog: int, stop_at: float,
                  finished: list[tuple[float, str]]) -> None:
    """Keep ``backlog`` plans queued or running; note when each finishes."""
    open_ids: set[str] = set(ids)
    async with httpx.AsyncClient(base_url=srv.base, timeout=30, headers=srv.auth) as c:
        while time.perf_counter() < stop_at:
            for pid in list(open_ids):
                d = (await c.get(f"/plans/{pid}")).json()
                if d["status"] in ("done", "failed", "cancelled"):
                    open_ids.discard(pid)
                    finished.append((time.perf_counter(), d["status"]))
            while len(open_ids) < backlog:
                r = await c.post("/plans", json={**body, "seed": random.randrange(2**31)})
                r.raise_for_status()
                pid = r.json()["id"]
                open_ids.add(pid)
                ids.append(pid)
            await asyncio.sleep(0.5)


async def _run(srv: ServerProcess, args) -> dict:
    body = {"map_id": args.scene, "algorithm": "gspsode", "population": args.population,
            "iterations": args.iterations, "waypoints": 25}
    ids: list[str] = []
    async with httpx.AsyncClient(base_url=srv.base, timeout=30, headers=srv.auth) as c:
        # a few done plans first, so the clients also read big finished results
        for _ in range(2):
            r = await c.post("/plans", json={**body, "seed": len(ids)})
            r.raise_for_status()
            ids.append(r.json()["id"])
    for pid in list(ids):
        await asyncio.to_thread(srv.wait_plan, pid, 600)
    warm_stop = time.perf_counter() + 1e9
    finished: list[tuple[float, str]] = []
    feed = asyncio.create_task(_feeder(srv, body, ids, args.backlog, warm_stop, finished))  # appends to ids
    # wait until every worker is busy
    async with httpx.AsyncClient(base_url=srv.base, timeout=30, headers=srv.auth) as c:
        for _ in range(600):
            h = (await c.get("/health")).json()
            if h["running_plans"] >= 1 and h["queue_depth"] >= 1:  # legs of running plans fill the pool
                break
            await asyncio.sleep(0.2)
    health_before = h
    # the clients exist (and have connected once) before the clock starts: creating an httpx
    # client builds an SSL context, ~25 ms of this process's time each
    clients = [httpx.AsyncClient(base_url=srv.base, timeout=30, headers=srv.auth, limits=httpx.Limits(max_connections=1))
               for _ in range(args.clients)]
    await asyncio.gather(*(c.get("/health") for c in clients))
    t_start = time.perf_counter()
    stop_at = t_start + args.duration
    lat: list[float] = []
    errors: list[str] = []
    rng = random.Random(1)
    pollers = [asyncio.create_task(_poller(c, ids, stop_at, args.think, lat, errors, random.Random(rng.random())))
               for c in clients]
    samples = []
    async with httpx.AsyncClient(base_url=srv.base, timeout=30, headers=srv.auth) as c:
        while time.perf_counter() < stop_at:
            samples.append((await c.get("/health")).json())
            await asyncio.sleep(2.0)
    await asyncio.gather(*pollers)
    feed.cancel()
    elapsed = time.perf_counter() - t_start
    done_in_window = [s for t, s in finished if t_start <= t <= stop_at]
    a = np.asarray(lat) * 1e3
    busy = [(s["running_plans"], s["queue_depth"]) for s in samples]
    return {
        "clients": args.clients, "think_s": args.think, "duration_s": round(elapsed, 1), "workers": srv.workers,
        "plan": body, "requests": int(a.size), "errors": len(errors), "error_kinds": sorted(set(errors)),
        "requests_per_s": round(a.size / elapsed, 1),
        "latency_ms": {"p50": round(float(np.percentile(a, 50)), 2), "p90": round(float(np.percentile(a, 90)), 2),
                       "p99": round(float(np.percentile(a, 99)), 2), "max": round(float(a.max()), 2)},
        "plans_finished": len(done_in_window), "plans_done": done_in_window.count("done"),
        "plans_per_min": round(len(done_in_window) * 60.0 / elapsed, 2),
        "running_queued_samples": busy, "health_at_start": health_before,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clients", type=int, default=20)
    ap.add_argument("--think", type=float, default=0.1, help="seconds each client waits between requests")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--scene", default="scene1")
    ap.add_argument("--population", type=int, default=100)
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--backlog", type=int, default=4, help="plans kept queued or running")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    with ServerProcess(workers=args.workers) as srv:
        res = asyncio.run(_run(srv, args))
    if args.json:
        print(json.dumps(res))
        return 0
    lm = res["latency_ms"]
    print(f"GET /plans/{{id}}: {res['clients']} clients, think {res['think_s']} s, {res['duration_s']} s, "
          f"{res['workers']} workers planning {args.scene} (P={args.population}, I={args.iterations}, N=25)")
    print(f"  requests {res['requests']} ({res['requests_per_s']}/s), errors {res['errors']} {res['error_kinds']}")
    print(f"  latency ms: p50 {lm['p50']}  p90 {lm['p90']}  p99 {lm['p99']}  max {lm['max']}")
    print(f"  plans finished {res['plans_finished']} ({res['plans_per_min']}/min); (running, queued) sampled: "
          f"{res['running_queued_samples']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
