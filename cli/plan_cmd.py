"""``corridor plan SCENE|MAPFILE``: plan an inspection route, print the cost against the grid
lower bound, write ``path.json`` and a picture (top and side views plus the convergence curve)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cli.common import add_common, add_dust_flag, emit, out_dir
from mapping.defaults import DEFAULT_SAFETY_DISTANCE_M, DEFAULT_UAV_RADIUS_M


def register(sub: argparse._SubParsersAction) -> None:
    from planner.algorithms import ALGORITHMS

    p = sub.add_parser("plan", help="plan an inspection route on a scene or a map file",
                       description="Plan start -> inspection points -> end on a scene (scene1, missions/scenes/...) "
                                   "or a map/point-cloud file (then give --start, --points, --end).")
    p.add_argument("source", help="scene name or folder, or a .npz map / point-cloud file")
    p.add_argument("--algorithm", default="gspsode", choices=list(ALGORITHMS),
                   help="optimiser (default gspsode); 'grid' is the grid reference path itself")
    p.add_argument("--init", default="seeded", choices=["seeded", "random"],
                   help="seeded (default): start from the grid reference path and the clear straight chords, "
                        "never end worse than them; random: the paper's random initial populations")
    p.add_argument("--stall", type=int, default=None,
                   help="end a leg after this many iterations without improvement (default: 20 when seeded, "
                        "0 = always the whole budget)")
    p.add_argument("--population", type=int, default=100, help="population size P (default 100)")
    p.add_argument("--iterations", type=int, default=100, help="iterations I (default 100); budget P x I per leg")
    p.add_argument("--waypoints", type=int, default=25, help="free waypoints N per leg (default 25, the paper's)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0); same seed, same path")
    p.add_argument("--start", help="map file only: start 'x,y,z' (metres, ENU)")
    p.add_argument("--points", default="", help="map file only: inspection points 'x,y,z;x,y,z;...'")
    p.add_argument("--end", help="map file only: end 'x,y,z'")
    p.add_argument("--safety-distance", type=float, default=None,
                   help=f"safety distance l in metres (default: the scene's, else {DEFAULT_SAFETY_DISTANCE_M})")
    p.add_argument("--uav-radius", type=float, default=None, help=f"UAV radius in metres (default: the scene's, else {DEFAULT_UAV_RADIUS_M})")
    p.add_argument("--required-clearance", default=None, metavar="M|none",
                   help="clearance the plan keeps wherever the corridor has room, as a hard constraint (default: "
                        "UAV radius + the flight profile's tracking margin, flight.profile.PX4_TRACKING_MARGIN_M, "
                        "since a plan is made to be flown); 'none': the paper's cost alone. Stretches where the "
                        "corridor has no room are listed in path.json's low_clearance")
    p.add_argument("--resolution", type=float, default=None, help="voxel size for point-cloud files / scenes")
    p.add_argument("--workers", type=int, default=1, help="run legs in this many processes (default 1)")
    p.add_argument("--no-lower-bound", action="store_true", help="skip the grid shortest-path reference")
    add_dust_flag(p)
    add_common(p)
    p.set_defaults(func=plan_cmd)


def parse_points(text: str | None, what: str) -> list[list[float]]:
    """'x,y,z;x,y,z' -> [[x, y, z], ...]; PlanError naming the bad entry."""
    from planner.errors import PlanError

    if text is None or not text.strip():
        return []
    out = []
    for k, item in enumerate(t for t in text.split(";") if t.strip()):
        parts = item.replace(" ", "").split(",")
        try:
            xyz = [float(v) for v in parts]
        except ValueError:
            xyz = []
        if len(xyz) != 3:
            raise PlanError(f"{what}: entry {k + 1} {item.strip()!r} is not 'x,y,z' in metres")
        out.append(xyz)
    return out


def build_problem(args: argparse.Namespace):
    """(RouteProblem, map, scene-or-None) from the command line."""
    import numpy as np

    from mapping import Map, load_scene
    from mapping.scenes import resolve_scene_path
    from planner import RouteProblem
    from planner.errors import PlanError

    if resolve_scene_path(args.source):
        if args.start or args.end or args.points:
            raise PlanError("--start/--points/--end are for map files; a scene has its own points")
        sc = load_scene(args.source, args.resolution)
        fixed, m = sc.fixed_points, sc.map
        l = sc.safety_distance if args.safety_distance is None else args.safety_distance
        r = sc.uav_radius if args.uav_radius is None else args.uav_radius
        name = sc.name
    else:
        if not Path(args.source).exists():
            raise PlanError(f"{args.source}: no such scene or file")
        if not args.start or not args.end:
            raise PlanError("a map file needs --start 'x,y,z' and --end 'x,y,z' (and optionally --points)")
        m = Map.from_file(args.source, args.resolution or 0.1, dust_filter=args.dust_filter)
        start, end = parse_points(args.start, "--start"), parse_points(args.end, "--end")
        if len(start) != 1 or len(end) != 1:
            raise PlanError("--start and --end take one point 'x,y,z' each")
        fixed = np.array(start + parse_points(args.points, "--points") + end)
        l = DEFAULT_SAFETY_DISTANCE_M if args.safety_distance is None else args.safety_distance
        r = DEFAULT_UAV_RADIUS_M if args.uav_radius is None else args.uav_radius
        sc, name = None, m.name
    problem = RouteProblem(m, fixed, n_waypoints=args.waypoints, safety_distance=l, uav_radius=r,
                           name=name, scene=sc.name if sc is not None else None,
                           required_clearance=required_clearance(args.required_clearance, r))
    return problem, m, sc


def required_clearance(text: str | None, uav_radius: float) -> float | None:
    """``--required-clearance``: None for 'none', the UAV radius + the flight profile's tracking
    margin when not given, else the number (PlanError when it is not one)."""
    from flight.profile import Profile
    from planner.errors import PlanError

    if text is None:
        return uav_radius + Profile().tracking_margin_m
    if text.strip().lower() == "none":
        return None
    try:
        return float(text)
    except ValueError:
        raise PlanError(f"--required-clearance must be metres or 'none', got {text!r}") from None


def plan_cmd(args: argparse.Namespace) -> int:
    from planner import plan_route
    from planner.errors import PlanError

    if args.workers < 1:
        raise PlanError(f"--workers must be >= 1, got {args.workers}")
    problem, m, sc = build_problem(args)
    bar = None
    if not args.json:
        from tqdm import tqdm

        bar = tqdm(total=1000, file=sys.stderr, desc=f"{args.algorithm} {problem.name}", unit="‰",
                   bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}<{remaining} {postfix}")

    def progress(frac: float, best: float) -> None:
        if bar is not None:
            bar.update(int(frac * 1000) - bar.n)
            bar.set_postfix_str(f"cost {best:.2f}", refresh=False)

    kw = {"algorithm": args.algorithm, "population": args.population, "iterations": args.iterations,
              "seed": args.seed, "progress": progress, "lower_bound": not args.no_lower_bound, "init": args.init,
              "stall": "auto" if args.stall is None else (args.stall or None)}
    try:
        if args.workers > 1:
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(args.workers) as ex:
                result = plan_route(problem, leg_map=ex.map, **kw)
        else:
            result = plan_route(problem, **kw)
    finally:
        if bar is not None:
            bar.close()
    out = out_dir(args, f"out/plan-{problem.name}-{result.algorithm}")
    if sc is None:  # a map file or scan: keep the map as planned on beside the path (fly, export, replay load it)
        result.map_file = problem.map.save(out / "map.npz").name
    path_file = result.save(out / "path.json")
    png = save_plan_png(result, m, out / "path.png")
    summary = result.summary()
    summary.update({"algorithm": result.algorithm, "init": result.settings.get("init"), "map": result.map,
                    "scene": result.scene, "seed": result.seed,
                    "safety_distance": result.safety_distance, "uav_radius": result.uav_radius,
                    "legs": result.legs, "leg_lower_bounds": result.leg_lower_bounds,
                    "required_clearance": result.required_clearance,
                    "low_clearance": [p.as_dict() for p in result.low_clearance],
                    "path_json": str(path_file), "png": str(png)})
    emit(args, summary, human)
    return 0


def human(s: dict) -> str:
    b = s["breakdown"]
    lb = s["lower_bound"]
    lines = [f"{s['algorithm']} ({s.get('init')} init) on {s['map']}: {'FEASIBLE' if s['feasible'] else 'INFEASIBLE'}, "
             f"cost {s['cost']:.3f} of the joined path ({s['evaluations']:,} evaluations, {s['wall_s']:.2f} s planning)",
             f"  F1 length {b['F1']:.2f} m   F2 safety {b['F2']:.3f}   F3 smoothness {b['F3']:.3f} "
             f"(turn {b['turn_rad']:.2f} rad, climb change {b['climb_change_rad']:.2f} rad)",
             f"  min clearance {b['min_clearance']:.3f} m (safety distance {s['safety_distance']} m, "
             f"UAV radius {s['uav_radius']} m)"]
    if s.get("required_clearance") is not None:
        low = s.get("low_clearance") or []
        lines.append(f"  required clearance {s['required_clearance']:.2f} m (UAV radius + tracking margin): "
                     + ("kept everywhere" if not low else
                        f"{len(low)} stretch(es) below it, " + "; ".join(
                            f"segment {p['segment']} {p['clearance_m']:.2f} m ({'narrow corridor' if p['narrow'] else 'room to keep it'})"
                            for p in low[:5])))
    if lb:
        lines.append(f"  length {s['length']:.2f} m vs grid lower bound {lb:.2f} m (+{100 * (s['length'] / lb - 1):.1f} %)")
    else:
        lines.append(f"  length {s['length']:.2f} m (no grid lower bound)")
    lines.append("  leg  cost      length   lower bound  min clear  feasible")
    lbs = s.get("leg_lower_bounds") or [None] * len(s["legs"])
    for i, (leg, l) in enumerate(zip(s["legs"], lbs, strict=True)):
        lines.append(f"  {i:>3}  {leg['cost']:<9.3f} {leg['length']:<8.2f} {'-' if l is None else f'{l:.2f}':<12} "
                     f"{leg['min_clearance']:<10.3f} {'yes' if leg['feasible'] else 'NO'}")
    lines.append(f"  wrote {s['path_json']} and {s['png']}")
    return "\n".join(lines)


def save_plan_png(result, m, path: Path) -> Path:
    """Path over the map (top and side views) and the convergence curve."""
    from mapping.render import draw_map, draw_path, draw_points, new_figure, save_png

    fig, (top, side, curve) = new_figure(m, extra_rows=1)
    draw_map(top, side, m)
    fp = result.fixed_points
    draw_path(top, side, result.path, f"{result.algorithm} ({result.length:.1f} m)", "tab:blue")
    top.plot(result.path[:, 0], result.path[:, 1], ".", color="tab:blue", ms=3)
    draw_points(top, side, fp[0], fp[1:-1], fp[-1])
    c = result.curve
    curve.plot(range(1, len(c) + 1), c, color="tab:blue")
    curve.set_yscale("log")
    curve.set_xlabel("iteration")
    curve.set_ylabel("best cost (sum of legs)")
    curve.set_title(f"convergence: final {result.cost:.2f}"
                    + ("" if result.lower_bound is None else f"; length {result.length:.1f} m, lower bound {result.lower_bound:.1f} m"))
    curve.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return save_png(fig, path, dpi=100)
