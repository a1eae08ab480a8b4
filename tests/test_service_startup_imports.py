"""What the API process loads: ``corridor serve`` imports the app, builds it and runs its start-up
(the store, the scene maps, the routes) without numba, scipy, matplotlib or open3d, each 0.3-1
CPU-s of every server start (the suite starts ~28 servers on 2 cores); the workers import the
planner themselves. A plan request is then checked (``POST /plans``: the route's checks against
the map) without them, and what a plan's driver unpickles from the workers (a leg's
``AlgorithmResult``) needs none of them either."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from service.testing import TEST_SCENES

pytestmark = pytest.mark.slow  # a fresh interpreter importing and starting the service: 2-4 s

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numba", "scipy", "matplotlib", "open3d")

SCRIPT = """
import asyncio, json, sys
HEAVY = {heavy!r}
loaded = {{}}
def note(stage):
    loaded[stage] = sorted(m for m in HEAVY if m in sys.modules)

from service.app import create_app
from service.settings import Settings
note("import service.app")
app = create_app(Settings(data_dir={data!r}), start_jobs=False)

async def start():
    async with app.router.lifespan_context(app):
        note("create_app and its start-up")
        from service.plan_requests import resolve_request
        from service.schemas import PlanRequest
        s = app.state
        resolve_request(PlanRequest(map_id="scene1"), s.settings, s.store, s.maps)
        note("a plan request checked")
        import planner.algorithms.base  # AlgorithmResult: a leg's result, unpickled by the driver
        note("a leg's result unpickled")

asyncio.run(start())
print(json.dumps(loaded))
"""


def test_the_api_process_starts_without_the_planners_heavy_modules(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "CORRIDOR_SCENES": TEST_SCENES}
    env.pop("CORRIDOR_API_TOKEN", None)
    done = subprocess.run([sys.executable, "-c", SCRIPT.format(heavy=HEAVY, data=str(tmp_path / "data"))],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    loaded = json.loads(done.stdout.strip().splitlines()[-1])
    assert loaded == {"import service.app": [], "create_app and its start-up": [], "a plan request checked": [],
                      "a leg's result unpickled": []}
