"""``corridor bench``: the paper's Table 3 protocol (``planner.bench``): six algorithms, three
scenes, 10 runs each, the same budget for all; prints the Markdown table, writes results.json,
table.md and one convergence plot per scene under --out."""
from __future__ import annotations

import argparse
import sys

from cli.common import add_common, emit, out_dir


def _names(values: list[str] | None) -> list[str] | None:
    """Accept both ``--scenes scene1 scene3`` and ``--scenes scene1,scene3``."""
    if not values:
        return None
    return [v for item in values for v in item.split(",") if v.strip()]


def register(sub: argparse._SubParsersAction) -> None:
    from planner.bench import PRESETS

    d, pp = PRESETS["default"], PRESETS["paper"]
    p = sub.add_parser(
        "bench", help="Table 3 benchmark: every algorithm on every scene, repeated runs",
        description=(f"Run the paper's Table 3 protocol. Default preset: P = {d['population']}, "
                     f"N = {d['waypoints']}, I = {d['iterations']}, {d['runs']} runs (a few minutes); "
                     f"--paper: P = {pp['population']}, N = {pp['waypoints']}, I = {pp['iterations']}, "
                     f"{pp['runs']} runs."))
    p.add_argument("--paper", action="store_true", help="the paper's preset (P = 500, N = 25, I = 500)")
    p.add_argument("--scenes", nargs="+", metavar="SCENE", help="scenes to run (default scene1 scene2 scene3)")
    p.add_argument("--algorithms", nargs="+", metavar="NAME",
                   help="algorithms to run (default gspsode spso pso de ga aco)")
    p.add_argument("--runs", type=int, default=None, help="runs per algorithm and scene (preset: 10)")
    p.add_argument("--population", type=int, default=None, help="population P (overrides the preset)")
    p.add_argument("--iterations", type=int, default=None, help="iterations I (overrides the preset)")
    p.add_argument("--waypoints", type=int, default=None, help="free waypoints N per leg (overrides the preset)")
    p.add_argument("--seed", type=int, default=0, help="seed of run 1; run r uses seed + r - 1 (default 0)")
    p.add_argument("--init", choices=["random", "seeded"], default="random",
                   help="initial populations: random (default, the paper's Table 3 protocol) or seeded with the "
                        "grid reference path (what `corridor plan` does)")
    p.add_argument("--quiet", action="store_true", help="no per-run progress lines on stderr")
    add_common(p)
    p.set_defaults(func=bench_cmd)


def bench_cmd(args: argparse.Namespace) -> int:
    from planner.bench import make_config, markdown_table, run_benchmark

    cfg = make_config("paper" if args.paper else "default", scenes=_names(args.scenes),
                      algorithms=_names(args.algorithms), runs=args.runs, population=args.population,
                      iterations=args.iterations, waypoints=args.waypoints, seed=args.seed, init=args.init)
    out = out_dir(args, f"out/bench-{cfg.preset}")  # after the options are validated

    def log(line: str) -> None:
        if not args.quiet:
            sys.stderr.write(line + "\n")
            sys.stderr.flush()

    result = run_benchmark(cfg, out, log=log)
    summary = {"config": result["config"], "scenes": result["scenes"], "summary": result["summary"],
               "wall_s": result["wall_s"], "out": str(out),
               "files": [str(out / "results.json"), str(out / "table.md")]
               + [str(out / f"convergence-{s}.png") for s in result["scenes"]]}
    emit(args, summary, lambda s: markdown_table(result) + f"\n\nwrote {out}/ (results.json, table.md, "
                                                          f"convergence-*.png) in {s['wall_s']:.0f} s")
    return 0
