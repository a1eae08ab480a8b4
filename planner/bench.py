"""The paper's Table 3 protocol as a library function: every algorithm on every scene, R runs
each, the same population, waypoints and iterations (so the same P x I evaluations per leg)
for all, through ``planner.plan_route`` (exactly what ``corridor plan`` runs).

Run r of every algorithm uses seed ``seed + r``, so the comparison is paired: on a scene all
algorithms see the same seeds, and a rerun reproduces every number but the timings.

Per run it records the route cost (F of the joined path; ``cost_legs``: the sum of the legs'
objectives, what the algorithms minimise, Table 3's "fitness"),
feasibility and minimum clearance as the cost function measures them (samples every half voxel)
and, independently, the exact minimum clearance over every voxel each path segment passes
through (``planner.reference.segment_min_clearance``), the joined path's length, the grid
reference length (``planner.reference``), the evaluations, wall time and the convergence
curve. ``summarise`` turns the runs into the per-scene table.
"""
from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mapping import load_scene
from mapping.scenes import resolve_scene_path, scene_names
from planner import RouteProblem, plan_route
from planner.algorithms import ALGORITHMS
from planner.errors import PlanError
from planner.reference import ReferenceCache, segment_min_clearance

PRESETS: dict[str, dict[str, int]] = {
    # finishes in a few minutes on a 2-core machine (all 6 algorithms x 3 scenes x 10 runs)
    "default": {"population": 100, "iterations": 100, "waypoints": 25, "runs": 10},
    # the paper's Section 4.1 setting
    "paper": {"population": 500, "iterations": 500, "waypoints": 25, "runs": 10},
}
ALGORITHM_ORDER = ["gspsode", "spso", "pso", "de", "ga", "aco"]  # Table 3's order
SCENES = ["scene1", "scene2", "scene3"]


@dataclass
class BenchConfig:
    scenes: list[str]
    algorithms: list[str]
    runs: int
    population: int
    iterations: int
    waypoints: int
    seed: int = 0
    preset: str = "default"
    init: str = "random"  # the paper's protocol: random initial populations (Table 3)

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def make_config(preset: str = "default", scenes: Sequence[str] | None = None, algorithms: Sequence[str] | None = None,
                runs: int | None = None, population: int | None = None, iterations: int | None = None,
                waypoints: int | None = None, seed: int = 0, init: str = "random") -> BenchConfig:
    """A preset with overrides; PlanError for unknown presets, scenes or algorithms."""

    if preset not in PRESETS:
        raise PlanError(f"unknown preset {preset!r} (choose from {', '.join(PRESETS)})")
    base = PRESETS[preset]
    algs = [a.lower() for a in (algorithms or ALGORITHM_ORDER)]
    for a in algs:
        if a not in ALGORITHMS:
            raise PlanError(f"unknown algorithm {a!r} (choose from {', '.join(ALGORITHMS)})")
    cfg = BenchConfig(scenes=list(scenes or SCENES), algorithms=algs,
                      runs=int(base["runs"] if runs is None else runs),
                      population=int(base["population"] if population is None else population),
                      iterations=int(base["iterations"] if iterations is None else iterations),
                      waypoints=int(base["waypoints"] if waypoints is None else waypoints),
                      seed=int(seed), preset=preset, init=str(init))
    if cfg.init not in ("random", "seeded"):
        raise PlanError(f"init must be 'random' (the paper's protocol) or 'seeded', got {init!r}")
    for name in ("runs", "population", "iterations", "waypoints"):
        if getattr(cfg, name) < 1:
            raise PlanError(f"{name} must be >= 1, got {getattr(cfg, name)}")
    if cfg.seed < 0:
        raise PlanError(f"seed must be >= 0, got {cfg.seed}")
    if not cfg.scenes:
        raise PlanError("no scenes to run")

    for sc in cfg.scenes:
        if resolve_scene_path(sc) is None:
            raise PlanError(f"{sc}: not a scene (choose from {', '.join(scene_names())} or give a scene folder)")
    return cfg


def run_benchmark(cfg: BenchConfig, out_dir: str | Path | None = None,
                  log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the protocol; returns {"config", "scenes": {name: scene info}, "records": [...],
    "summary": {...}}. With ``out_dir`` it writes results.json after every run (so a long run
    that is interrupted keeps what it did), and at the end table.md and convergence-<scene>.png."""

    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    records: list[dict[str, Any]] = []
    scenes_info: dict[str, dict[str, Any]] = {}
    t_all = time.perf_counter()
    for scene_name in cfg.scenes:
        sc = load_scene(scene_name)
        problem = RouteProblem.from_scene(sc, n_waypoints=cfg.waypoints)
        t0 = time.perf_counter()
        references = ReferenceCache(problem)  # computed once per scene, shared by its runs
        refs = references.at(sc.safety_distance)
        lb_s = time.perf_counter() - t0
        lengths = [r.length for r in refs]
        lb = None if any(v is None for v in lengths) else float(sum(v for v in lengths if v is not None))
        scenes_info[sc.name] = {
            "safety_distance": sc.safety_distance, "uav_radius": sc.uav_radius, "legs": problem.n_legs,
            "lower_bound": lb, "lower_bound_s": round(lb_s, 3),
            "lower_bound_legs": [{"length": r.length, "clearance_used": r.clearance_used, "note": r.note}
                                 for r in refs]}
        for alg in cfg.algorithms:
            for run in range(cfg.runs):
                seed = cfg.seed + run
                res = plan_route(problem, algorithm=alg, population=cfg.population,
                                 iterations=cfg.iterations, seed=seed, init=cfg.init, references=references)
                path = np.asarray(res.path)
                exact = float(segment_min_clearance(sc.map, path[:-1], path[1:]).min())
                inside = bool(sc.map.contains(path).all())
                bd = res.breakdown
                rec = {"algorithm": alg, "scene": sc.name, "run": run, "seed": seed,
                       "cost": float(res.cost), "cost_legs": None if res.cost_legs is None else float(res.cost_legs), "init": cfg.init,
                       "feasible": bool(res.feasible),
                       "length": float(res.length), "lower_bound": res.lower_bound,
                       "min_clearance": float(bd["min_clearance"]), "min_clearance_exact": exact,
                       "feasible_exact": bool(inside and exact >= sc.uav_radius),
                       "safety_distance": sc.safety_distance, "uav_radius": sc.uav_radius,
                       "F1": float(bd["F1"]), "F2": float(bd["F2"]), "F3": float(bd["F3"]),
                       "evaluations": int(res.evaluations), "wall_s": float(res.wall_s),
                       "evaluations_per_s": float(res.evaluations / max(res.wall_s, 1e-9)),
                       "population": cfg.population, "iterations": cfg.iterations,
                       "waypoints": cfg.waypoints, "curve": [float(c) for c in res.curve]}
                records.append(rec)
                if log is not None:
                    log(f"{sc.name} {alg:8s} run {run + 1:2d}/{cfg.runs}  cost {rec['cost']:10.2f}  "
                        f"{'feasible' if rec['feasible'] else 'INFEASIBLE'}  length {rec['length']:.2f} m  "
                        f"min clearance {exact:.3f} m  {rec['wall_s']:.2f} s")
                if out is not None:
                    _write_json(out / "results.json", records)
    result = {"config": cfg.as_dict(), "scenes": scenes_info, "records": records,
              "summary": summarise(records, cfg.algorithms), "wall_s": time.perf_counter() - t_all}
    if out is not None:
        _write_json(out / "results.json", records)
        _write_json(out / "bench.json", {k: v for k, v in result.items() if k != "records"})
        (out / "table.md").write_text(markdown_table(result) + "\n")
        for scene_name in scenes_info:
            save_convergence_plot(records, scene_name, out / f"convergence-{scene_name}.png", cfg.algorithms)
    return result


def _write_json(path: Path, obj: object) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(obj, indent=1))
    tmp.replace(path)


def summarise(records: list[dict[str, Any]], algorithms: list[str] | None = None) -> dict[str, Any]:
    """{scene: {algorithm: stats}} with best, mean, std (sample, ddof=1), runtime, feasible
    count, min clearance (both measures), mean length, evaluations/s; plus per scene which
    algorithm has the lowest mean cost."""
    out: dict[str, dict[str, Any]] = {}
    scenes = list(dict.fromkeys(r["scene"] for r in records))
    algs = algorithms or list(dict.fromkeys(r["algorithm"] for r in records))
    for s in scenes:
        per: dict[str, dict[str, Any]] = {}
        for a in algs:
            rs = [r for r in records if r["scene"] == s and r["algorithm"] == a]
            if not rs:
                continue
            c = np.array([r["cost"] for r in rs])
            per[a] = {"runs": len(rs), "best": float(c.min()), "mean": float(c.mean()),
                      "std": float(c.std(ddof=1)) if len(c) > 1 else 0.0,
                      "runtime_s": float(np.mean([r["wall_s"] for r in rs])),
                      "feasible": int(sum(r["feasible"] for r in rs)),
                      "feasible_exact": int(sum(r["feasible_exact"] for r in rs)),
                      "min_clearance": float(min(r["min_clearance"] for r in rs)),
                      "min_clearance_exact": float(min(r["min_clearance_exact"] for r in rs)),
                      "length_mean": float(np.mean([r["length"] for r in rs])),
                      "lower_bound": rs[0]["lower_bound"],
                      "evaluations": int(rs[0]["evaluations"]),
                      "evaluations_per_s": float(np.mean([r["evaluations_per_s"] for r in rs]))}
        lowest = min(per, key=lambda a: per[a]["mean"]) if per else None
        out[s] = {"algorithms": per, "lowest_mean": lowest,
                  "safety_distance": records[[r["scene"] for r in records].index(s)]["safety_distance"],
                  "uav_radius": records[[r["scene"] for r in records].index(s)]["uav_radius"]}
    return out


def markdown_table(result: dict[str, Any]) -> str:
    """One Markdown table per scene (Table 3's best / mean / std / runtime, plus feasibility,
    clearance, length against the reference and throughput)."""
    cfg = result["config"]
    lines = [f"Preset `{cfg['preset']}`: P = {cfg['population']}, N = {cfg['waypoints']}, "
             f"I = {cfg['iterations']}, {cfg['runs']} runs per algorithm and scene (seeds "
             f"{cfg['seed']}..{cfg['seed'] + cfg['runs'] - 1}); initialisation: "
             + ("random (the paper's protocol)" if cfg.get("init", "random") == "random" else
                "seeded with the grid reference path and the clear chords")
             + "; cost = F (Eq. 7) of the joined path, each turn at an inspection point counted once; "
               "runtime = mean wall time per run."]
    for s, info in result["summary"].items():
        sc = result["scenes"].get(s, {})
        lb = sc.get("lower_bound")
        fallback = [k for k, leg in enumerate(sc.get("lower_bound_legs", []))
                    if leg["clearance_used"] is not None and leg["clearance_used"] < info["safety_distance"]]
        lines += ["", f"### {s}", "",
                  f"Safety distance l = {info['safety_distance']} m, UAV radius r = {info['uav_radius']} m. "
                  f"Grid reference length {'n/a' if lb is None else f'{lb:.2f} m'}"
                  + (f" (legs {fallback} at the UAV radius: not joined at l)" if fallback else
                     " (every leg at clearance >= l)") + ".", "",
                  "| algorithm | best | mean | std | runtime (s) | feasible | min clearance (m) | "
                  "length (m) / reference | evaluations/s |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for a, st in info["algorithms"].items():
            mean = f"**{st['mean']:.2f}**" if a == info["lowest_mean"] else f"{st['mean']:.2f}"
            ratio = f" ({st['length_mean'] / lb:.3f})" if lb else ""
            feas = f"{st['feasible']}/{st['runs']}"
            if st["feasible_exact"] != st["feasible"]:
                feas += f" (exact {st['feasible_exact']}/{st['runs']})"
            lines.append(
                f"| {a} | {st['best']:.2f} | {mean} | {st['std']:.2f} | {st['runtime_s']:.2f} | "
                f"{feas} | {st['min_clearance_exact']:.3f} vs l = {info['safety_distance']} | "
                f"{st['length_mean']:.2f}{ratio} | {st['evaluations_per_s']:,.0f} |")
        g = info["algorithms"].get("gspsode")
        if g is not None and len(info["algorithms"]) > 1:
            low = info["lowest_mean"]
            if low == "gspsode":
                lines += ["", f"GSPSODE has the lowest mean cost on {s}."]
            else:
                lo = info["algorithms"][low]
                lines += ["", f"GSPSODE does **not** have the lowest mean cost on {s}: {low} has "
                              f"{lo['mean']:.2f} against GSPSODE's {g['mean']:.2f}."]
    lines += ["", "min clearance: the smallest exact clearance over every voxel any path segment of any run "
                  "passes through; feasible: runs whose every cost sample keeps the UAV radius (exact: "
                  "every voxel every segment passes through, shown when it differs)."]
    return "\n".join(lines)


def save_convergence_plot(records: list[dict[str, Any]], scene: str, path: str | Path,
                          algorithms: list[str] | None = None) -> Path:
    """Mean best-cost curve of each algorithm on one scene (log cost axis: infeasible costs
    are orders of magnitude above feasible ones)."""
    import matplotlib  # lazy: matplotlib (~0.5 s) only when a picture is drawn

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy, with matplotlib above

    algs = algorithms or list(dict.fromkeys(r["algorithm"] for r in records))
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for a in algs:
        curves = [r["curve"] for r in records if r["scene"] == scene and r["algorithm"] == a]
        if not curves:
            continue
        m = max(len(c) for c in curves)
        arr = np.array([c + [c[-1]] * (m - len(c)) for c in curves])
        ax.plot(np.arange(1, m + 1), arr.mean(axis=0), label=a, lw=1.6)
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("mean best cost (sum over legs)")
    ax.set_title(f"{scene}: convergence (mean of the runs)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
