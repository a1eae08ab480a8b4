"""``corridor fly SCENE|PATH.json [--vehicle builtin|px4-sitl|URL] [--speed ...]``: plan (for a
scene), build the mission, fly it on a MAVLink vehicle (the built-in one by default;
``px4-sitl`` starts a fresh PX4 SITL SIH from ``$CORRIDOR_PX4_SITL``; a URL such as
``udpin://0.0.0.0:14540`` flies a vehicle started by hand), print the tracking report and write
``report.json``, ``track.csv``, ``flight.tlog``, ``mission.plan`` and ``report.png`` to
``--out``. Ctrl-C lands the vehicle where it is and reports the partial flight (a second Ctrl-C
quits at once). Exit 0 when the targets are met, 1 when not (with ``--strict``), 2 on errors,
3 when the plan keeps less than UAV radius + tracking margin from obstacles at places not
accepted with ``--accept-places`` (nothing flown; the places are printed)."""
from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
import threading
import time
from pathlib import Path

from cli import fly_extras
from cli.common import add_common, emit, out_dir


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fly", help="fly a planned path (or plan a scene and fly it) on a MAVLink vehicle")
    p.add_argument("source", help="a scene name (scene1, scene2, scene3: planned first), a path.json, or a QGroundControl .plan")
    p.add_argument("--vehicle", metavar="builtin|px4-sitl|URL", default=None,
                   help="builtin (default): the built-in vehicle; px4-sitl: a fresh PX4 SITL SIH from $CORRIDOR_PX4_SITL; "
                        "or a MAVLink URL of a running vehicle (PX4 SITL started by hand: udpin://0.0.0.0:14540)")
    p.add_argument("--flat-ground", action="store_true",
                   help="the URL vehicle is a simulator whose ground is flat at home altitude (PX4 SIH started by hand): "
                        "anchor home on the lowest floor under the route")
    p.add_argument("--gps", choices=("on", "off"), default="on",
                   help="px4-sitl: off flies GPS-denied, on the simulated LiDAR localisation (docs/gps-denied.md)")
    p.add_argument("--odometry", metavar="map|odometry|FILE.json", default=None,
                   help="with --gps off: the localisation's error model, a preset (map: map-based localisation, the "
                        "default; odometry: LiDAR odometry drifting 1%% per 100 m) or a JSON object of "
                        "flight.odometry_model.OdometryErrorModel fields")
    p.add_argument("--map", metavar="SCENE|FILE", default=None,
                   help="the map the path was planned on (default: the path's map_file or scene); gives the floor "
                        "under the start and the flown clearance")
    p.add_argument("--speed", type=float, default=None, help="cruise speed m/s (profile default 1.0)")
    p.add_argument("--acceptance-radius", type=float, default=None, help="waypoint acceptance radius m (default 0.5)")
    p.add_argument("--hold", type=float, default=None, help="hold at inspection points, s (default 2)")
    p.add_argument("--takeoff-alt", type=float, default=None, help="takeoff altitude above home, m (default: the start point's)")
    p.add_argument("--final", choices=("land", "loiter"), default=None, help="after the last waypoint (default land)")
    p.add_argument("--profile", metavar="FILE.json", default=None, help="flight profile as a JSON object")
    p.add_argument("--speedup", type=float, default=1.0, help="built-in vehicle: simulated seconds per wall second")
    p.add_argument("--noise", type=float, default=0.0, help="built-in vehicle: disturbance level (1 = SIH-like)")
    p.add_argument("--seed", type=int, default=0, help="planner and built-in vehicle seed")
    p.add_argument("--population", type=int, default=60, help="planner population when flying a scene")
    p.add_argument("--iterations", type=int, default=60, help="planner iterations when flying a scene")
    p.add_argument("--waypoints", type=int, default=8, help="planner waypoints per leg when flying a scene")
    p.add_argument("--accept-places", metavar="SEG,SEG|all", default=None,
                   help="fly the plan although it keeps less than UAV radius + tracking margin from obstacles at these "
                        "places (segment indices, as the refusal lists them), or at all of them")
    p.add_argument("--strict", action="store_true", help="exit 1 when a target (points reached, max XTE, clearance) is missed")
    fly_extras.add_options(p)
    add_common(p)
    p.set_defaults(func=fly_cmd)


def _plan_scene(name: str, args) -> dict:
    """Plan a scene for flying as ``corridor plan`` does: with the flight safety distance
    (``flight_safety_distance``) and the clearance the vehicle needs (UAV radius + tracking margin)
    as a hard constraint, so the clearance gate refuses only the places the corridor has no room at."""
    from flight.clearance_gate import required_clearance
    from flight.profile import Profile, flight_safety_distance
    from mapping import load_scene
    from planner import RouteProblem, plan_route

    sc = load_scene(name)
    problem = RouteProblem(sc.map, sc.fixed_points, n_waypoints=args.waypoints,
                           safety_distance=flight_safety_distance(sc.safety_distance, sc.uav_radius),
                           uav_radius=sc.uav_radius, name=sc.name, scene=sc.name,
                           required_clearance=required_clearance(sc.uav_radius, Profile()))
    res = plan_route(problem, population=args.population, iterations=args.iterations, seed=args.seed, lower_bound=False)
    return res.to_json()


def fly_cmd(args: argparse.Namespace) -> int:
    from flight.clearance_gate import LowClearanceRefused, parse_accept
    from flight.errors import FlightError, FlightFileError
    from flight.plan_map import plan_map
    from flight.profile import Profile
    from flight.run import fly_plan
    from flight.vehicles import VehicleSpec
    from mapping.scenes import resolve_scene_path

    if args.speedup <= 0:
        raise FlightError(f"--speedup must be > 0, got {args.speedup}")
    # a bad --vehicle, --gps or --odometry fails now, not after planning a scene
    spec = VehicleSpec(args.vehicle, speedup=args.speedup, noise=args.noise, seed=args.seed,
                       flat_ground=True if args.flat_ground else None, gps=args.gps,
                       odometry=_odometry_model(args.odometry))
    src = args.source
    base_dir = None
    if src.endswith(".plan"):
        plan, name = None, Path(src).stem  # flown as it is: fly_extras.fly_plan_file
    elif resolve_scene_path(src):
        plan = _plan_scene(src, args)
        name = src
    else:
        p = Path(src)
        if not p.exists():
            raise FlightFileError(f"{src}: no such scene or path.json")
        try:
            plan = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise FlightFileError(f"cannot read {src}: {exc}") from exc
        name = p.stem
        base_dir = p.parent
    m = plan_map(args.map, plan if isinstance(plan, dict) else None, base_dir)
    base = {}
    if args.profile:
        try:
            base = json.loads(Path(args.profile).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise FlightFileError(f"cannot read profile {args.profile}: {exc}") from exc
        if not isinstance(base, dict):
            raise FlightFileError(f"{args.profile}: a profile is a JSON object")
    profile = Profile.from_json(base).with_changes(cruise_speed_m_s=args.speed, acceptance_radius_m=args.acceptance_radius,
                                                   hold_s=args.hold, takeoff_alt_m=args.takeoff_alt,
                                                   final_action=args.final)
    accept = parse_accept(args.accept_places)
    out = out_dir(args, f"out/fly-{name}")
    if plan is not None:
        (out / "path.json").write_text(json.dumps(plan))
    progress = fly_extras.progress_printer(args)  # tqdm bar, or nothing with --quiet / --json
    t0 = time.time()
    stop = threading.Event()
    with _ctrl_c_stops(stop):
        try:
            if plan is None:
                rep = fly_extras.fly_plan_file(Path(src), args.vehicle, profile, out, progress, speedup=args.speedup,
                                               noise=args.noise, seed=args.seed, stop_event=stop)
            else:
                rep = fly_plan(plan, spec, profile, out, progress=progress, corridor_map=m, stop_event=stop,
                               accept_places=accept)
        except LowClearanceRefused as exc:
            progress.close()
            return _refused(args, exc)
        except FlightError as exc:
            progress.close()
            if getattr(exc, "report", None) is not None and not args.json:
                sys.stderr.write(human(exc.report) + "\n")
            raise
        finally:
            progress.close()
    emit(args, rep, human)
    if args.junit:
        fly_extras.write_junit(args.junit, f"corridor fly {name}", fly_extras.junit_cases_fly(rep), time.time() - t0,
                               fly_extras.report_summary_properties(rep))
    return 1 if args.strict and not rep["targets"]["all_met"] else 0


def _refused(args: argparse.Namespace, exc) -> int:
    """Exit 3 with the places: what the operator must look at before accepting them."""
    check = exc.check
    if args.json:
        sys.stdout.write(json.dumps({"refused": True, "detail": str(exc), **check.as_dict()}) + "\n")
    else:
        sys.stderr.write(f"corridor: {exc}\n" + "".join(f"  {line}\n" for line in check.describe(check.refused)))
    return 3


def _odometry_model(spec: str | None):
    """``--odometry``: None, a preset name or a JSON file of error-model fields."""
    from flight.errors import FlightFileError
    from flight.odometry_model import OdometryErrorModel

    if spec is None:
        return None
    if spec in ("map", "odometry"):
        return OdometryErrorModel.preset(spec)
    try:
        fields = json.loads(Path(spec).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise FlightFileError(f"--odometry {spec}: not a preset (map, odometry) and not a readable JSON file: "
                              f"{exc}") from exc
    if not isinstance(fields, dict):
        raise FlightFileError(f"--odometry {spec}: an error model is a JSON object")
    preset = fields.pop("preset", "map")
    return OdometryErrorModel.preset(preset, **fields)


@contextlib.contextmanager
def _ctrl_c_stops(stop: threading.Event):
    """The first Ctrl-C asks the flight to land and end (its partial report follows); the
    second one interrupts at once."""
    def on_sigint(_signum, _frame):
        if stop.is_set():
            signal.signal(signal.SIGINT, previous)
            raise KeyboardInterrupt
        sys.stderr.write("\n  Ctrl-C: landing where the vehicle is; Ctrl-C again to quit at once\n")
        stop.set()

    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def human(r: dict) -> str:
    ct, tg, fl = r["cross_track"], r["targets"], r["flight"]
    cl = r.get("clearance") or {}
    lines = [f"flew {r['plan']} on {fl['url']} ({fl.get('vehicle_description') or fl.get('vehicle')}): "
             f"{r['mission_time_s']:.1f} s mission, {r['flown_length_m']:.1f} m flown of {r['planned_length_m']:.1f} m planned",
             f"  end: {r.get('end', 'mission complete')}",
             f"  anchor: {(r.get('anchor') or {}).get('note', 'home is the floor under the start point')}",
             f"  cross-track 3-D max {ct['max_m']:.2f} m, RMS {ct['rms_m']:.2f} m, p95 {ct['p95_m']:.2f} m",
             f"  inspection points reached: {'all' if tg['inspection_points_reached'] else 'MISSED ' + str(r['inspection_points_missed'])}",
             (f"  min clearance {cl['min_m']:.2f} m (UAV radius {cl['uav_radius_m']})" if cl else "  clearance: no map"),
             f"  targets {'met' if tg['all_met'] else 'MISSED'} (max XTE <= {tg['max_xte_limit_m']} m, RMS <= "
             f"{tg['rms_xte_limit_m']} m, every point reached, clearance > UAV radius)",
             *_localisation_lines(r.get("localisation")),
             *[f"  warning: {w}" for w in r.get("warnings") or []],
             f"  files in {Path(r['files']['report']).parent}"]
    return "\n".join(lines)


def _localisation_lines(loc: dict | None) -> list[str]:
    """The estimator error (estimate minus SIH's truth) of a PX4 SITL flight, per axis."""
    if not loc:
        return []
    err = (loc.get("estimator_error") or {}).get("raw")
    src = f"GPS {loc['gps']}: {loc['source']}"
    if loc.get("gps") == "off":
        src += f", {loc.get('sent')} fixes at {loc.get('rate_hz')} Hz, {loc.get('dropped')} dropped"
    lines = [f"  position source: {src}"]
    if err:
        lines.append("  estimator error (estimate - truth) RMS / max: " + ", ".join(
            f"{ax} {err[ax]['rms_m']:.3f} / {err[ax]['max_m']:.3f} m" for ax in "xyz"))
    if loc.get("failsafe"):
        lines.append(f"  FAILSAFE at t={loc['failsafe']['t_s']} s: {loc['failsafe']['why']}")
    return lines
