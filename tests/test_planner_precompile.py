"""planner.precompile (scripts/setup.sh runs it): after it, a plan compiles no numba kernel, so a
fresh install's first plan (a server's, the operator's) does not spend tens of seconds compiling
and several processes planning at once do not each compile the same kernels."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# In a process of its own (the test process may hold compiled kernels already): the precompile
# step, then plans of another corridor, dense and sparse, with numba's compile events recorded.
# A kernel (or a signature of one) the step leaves out is compiled by those plans; one it covers
# is only loaded, from numba's cache or from the step's own compilation in this process.
CHECK = """
import numpy as np
import numba.core.event as ev
from mapping import Map, SparseMap
from planner import RouteProblem, plan_route
from planner.precompile import compile_kernels
compile_kernels()
m = Map.from_boxes([{"min": [5, 0, 0], "max": [7, 2.5, 3]}, {"min": [9, 1.5, 0], "max": [9.4, 2.5, 3]}],
                   [[0, 0, 0], [12, 4, 3]], 0.1, name="corridor")
pts = [[1, 1, 1.5], [4, 3.2, 1.5], [8, 3.2, 1.2], [11, 1, 1.5]]
with ev.install_recorder("numba:compile") as rec:
    for cm in (m, SparseMap.from_dense(m, np.asarray(pts))):
        plan_route(RouteProblem(cm, pts, n_waypoints=6, safety_distance=0.4), population=12, iterations=5)
print(sorted({str(e.data["dispatcher"]) for _, e in rec.buffer}))
"""


@pytest.mark.slow  # a few seconds with numba's cache full (the suite's usual case), ~30 s with it empty
def test_a_plan_after_the_precompile_step_compiles_nothing():
    out = subprocess.run([sys.executable, "-c", CHECK], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    compiled = out.stdout.strip().splitlines()[-1]
    assert compiled == "[]", f"kernels the precompile step leaves for the first plan to compile: {compiled}"
