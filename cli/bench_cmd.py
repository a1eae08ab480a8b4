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
    p.add_argument("--peers", action="store_true",
                   help="instead of Table 3: the product's default plan beside the grid path, OMPL BIT*, CMA-ES (from the reference and from the plan) and "
                        "scipy DE on the same legs, cost F of the joined path, equal CPU time per leg "
                        "(needs the peers extra: pip install -e '.[peers]')")
    p.add_argument("--peer-cpu", type=float, default=0.5, help="--peers: CPU seconds per leg for each peer (default 0.5)")
    p.add_argument("--peer-methods", nargs="+", metavar="NAME", help="--peers: methods (default plan grid bitstar cma cma-plan de; cma-plan: CMA-ES started from the plan)")
    p.add_argument("--safety-distance", type=float, default=None,
                   help="--peers: safety distance l in metres instead of each scene's own")
    p.add_argument("--quiet", action="store_true", help="no per-run progress lines on stderr")
    add_common(p)
    p.set_defaults(func=bench_cmd)


def bench_cmd(args: argparse.Namespace) -> int:
    from planner.bench import make_config, markdown_table, run_benchmark

    if args.peers:
        return peers_cmd(args)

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


def peers_cmd(args: argparse.Namespace) -> int:
    """``corridor bench --peers``: one table per scene (``planner.peers``)."""
    import json

    from mapping import load_scene
    from mapping.jsonable import json_safe
    from planner import RouteProblem
    from planner.bench import SCENES
    from planner.errors import PlanError
    from planner.peers import METHODS, peers_table, reference_seconds, run_peers
    from planner.reference import ReferenceCache

    if not (args.peer_cpu > 0):
        raise PlanError(f"--peer-cpu must be > 0 seconds, got {args.peer_cpu}")
    runs = 5 if args.runs is None else args.runs
    if runs < 1:
        raise PlanError(f"--runs must be >= 1, got {runs}")
    methods = _names(args.peer_methods) or list(METHODS)
    for n in methods:
        if n not in METHODS:
            raise PlanError(f"unknown peer {n!r} (choose from {', '.join(METHODS)})")
    out = out_dir(args, "out/bench-peers")
    pop = 100 if args.population is None else args.population
    its = 100 if args.iterations is None else args.iterations
    n_wp = 25 if args.waypoints is None else args.waypoints
    scenes = _names(args.scenes) or SCENES
    log = (lambda _line: None) if args.quiet else (lambda line: (sys.stderr.write(line + "\n"), sys.stderr.flush()))
    tables, records, info = [], [], {}
    for name in scenes:
        sc = load_scene(name)
        problem = RouteProblem.from_scene(sc, n_waypoints=n_wp, **({} if args.safety_distance is None else
                                                                   {"safety_distance": args.safety_distance}))
        ref_s = reference_seconds(problem)
        references = ReferenceCache(problem)
        recs = run_peers(problem, methods, runs=runs, cpu_per_leg=args.peer_cpu, seed=args.seed,
                         population=pop, iterations=its, log=log, references=references)
        refs = references.at(problem.safety_distance)
        ref_len = None if any(r.length is None for r in refs) else float(sum(r.length for r in refs))
        info[sc.name] = {"legs": problem.n_legs, "reference_length": ref_len, "reference_cpu_s": ref_s}
        records += recs
        tables.append(f"### {sc.name}\n\n{problem.n_legs} legs, N = {n_wp}, {runs} runs, {args.peer_cpu:g} s CPU "
                      f"per leg for bitstar, cma, de; plan = `corridor plan` (GSPSODE P = {pop}, I = {its}, seeded, "
                      f"stall 20). Grid reference paths: {ref_s:.2f} s CPU (shared by plan, grid, cma, de; not in "
                      f"their CPU column).\n\n" + peers_table(recs, ref_len))
    text = "\n\n".join(tables)
    (out / "peers.md").write_text(text + "\n")
    (out / "peers.json").write_text(json.dumps(json_safe({"scenes": info, "records": records}), indent=1))
    emit(args, {"scenes": info, "records": records, "out": str(out)}, lambda _s: text + f"\n\nwrote {out}/peers.md, peers.json")
    return 0
