"""Voxelisation, octree and distance-field time and memory for the three scenes and a
1-million-point cloud. Prints a Markdown table; memory is measured (peak traced numpy/Python
allocations with tracemalloc for the numpy stages, process RSS growth for open3d's octree,
which lives outside Python's allocator).

    .venv/bin/python benchmarks/bench_mapping.py
"""
from __future__ import annotations

import gc
import time
import tracemalloc

import numpy as np
import psutil
import yaml

from mapping import voxelize
from mapping.distance import DistanceField
from mapping.octree import build_octree
from mapping.scenes import _rooms, resolve_scene_path, sample_scene_cloud


def measure(fn):
    gc.collect()
    tracemalloc.start()
    t0 = time.perf_counter()
    out = fn()
    dt = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return out, dt, peak


def _octree_in_child(grid, conn):
    """Build the octree in a fresh process so its RSS growth is the octree's alone."""
    import open3d  # noqa: F401  (load the library before the baseline reading)

    proc = psutil.Process()
    before = proc.memory_info().rss
    t0 = time.perf_counter()
    tree = build_octree(grid)
    dt = time.perf_counter() - t0
    conn.send((dt, proc.memory_info().rss - before))
    del tree


def octree_measure(grid):
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe()
    p = ctx.Process(target=_octree_in_child, args=(grid, child))
    p.start()
    dt, rss = parent.recv()
    p.join()
    return None, dt, rss


def row(name, pts, res, bounds=None):
    grid, t_vox, m_vox = measure(lambda: voxelize(pts, res, bounds=bounds))
    field, t_edt, m_edt = measure(lambda: DistanceField(grid))
    tree, t_oct, m_oct = octree_measure(grid)
    q = np.random.default_rng(0).uniform(grid.bounds[0], grid.bounds[1], (1_000_000, 3))
    _, t_q, _ = measure(lambda: field.clearance(q))
    _, t_ql, _ = measure(lambda: field.clearance(q, "linear"))
    del tree
    return (f"| {name} | {len(pts):,} | {res} | {' x '.join(map(str, grid.shape))} | {grid.occupied_count:,} "
            f"| {t_vox:.2f} s / {m_vox / 1e6:.0f} MB | {t_edt:.2f} s / {m_edt / 1e6:.0f} MB "
            f"| {t_oct:.2f} s / {m_oct / 1e6:.0f} MB | {1e3 * t_q:.0f} / {1e3 * t_ql:.0f} ms |")


def main() -> None:
    print("bool grid = 1 byte/cell; distance field = float32, 4 bytes/cell")
    print("| cloud | points | res (m) | grid | occupied | voxelise time / peak mem | distance field time / peak mem "
          "| octree time / RSS growth | 1 M clearance queries nearest / linear |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in ("scene1", "scene2", "scene3"):
        spec = yaml.safe_load(resolve_scene_path(name).read_text())
        pts = sample_scene_cloud(spec)
        rooms = _rooms(spec)
        bounds = np.stack([rooms[:, 0].min(0) - 0.5, rooms[:, 1].max(0) + 0.5])
        print(row(name, pts, float(spec["resolution"]), bounds), flush=True)
    # a 1-million-point synthetic scan: a 100 m x 4 m x 4 m tube surface with noise
    rng = np.random.default_rng(1)
    n = 1_000_000
    x = rng.uniform(0, 100, n)
    ang = rng.uniform(0, 2 * np.pi, n)
    pts = np.c_[x, 2 + 2 * np.cos(ang), 2 + 2 * np.sin(ang)] + rng.normal(0, 0.01, (n, 3))
    print(row("1M-point tube", pts, 0.1), flush=True)


if __name__ == "__main__":
    main()
