"""``corridor mission export PATH.json --format plan|wpl [--home LAT,LON,ALT]``: a planned path
as a QGroundControl ``.plan`` or a ``QGC WPL 110`` file, with the same mission the service and
``corridor fly`` build (``flight.mission.build_mission`` with the corridor profile).

The home (where the mission is anchored): ``--home``; else the map's georeference when the map
has one (the floor under the start point, and the map's own projection); else PX4 SITL's
default home, which the built-in vehicle uses too."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

SUFFIX = {"plan": ".plan", "wpl": ".waypoints"}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("mission", help="mission files of a planned path (.plan, WPL)")
    msub = p.add_subparsers(dest="mission_command", metavar="ACTION", required=True)
    e = msub.add_parser("export", help="write a path.json as a QGroundControl .plan or a QGC WPL 110 file")
    e.add_argument("path", metavar="PATH.json", help="a planned path (corridor plan / GET /plans/{id} result)")
    e.add_argument("--format", choices=sorted(SUFFIX), default="plan", help="plan (QGroundControl) or wpl (QGC WPL 110)")
    e.add_argument("--home", metavar="LAT,LON,ALT", default=None,
                   help="vehicle home, degrees and metres AMSL (default: the map's georeference, else PX4 SITL's home)")
    e.add_argument("--map", metavar="SCENE|FILE", default=None,
                   help="the map the path was planned on (default: the path's scene); gives the floor and the georeference")
    e.add_argument("-o", "--output", metavar="FILE", default=None,
                   help="output file (default: PATH with .plan / .waypoints; '-' for stdout)")
    e.add_argument("--speed", type=float, default=None, help="cruise speed m/s (profile default 1.0)")
    e.add_argument("--acceptance-radius", type=float, default=None, help="acceptance radius at the fixed points, m")
    e.add_argument("--hold", type=float, default=None, help="hold at inspection points and the end, s")
    e.add_argument("--final", choices=("land", "loiter"), default=None, help="after the last waypoint (default land)")
    e.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    e.set_defaults(func=export_cmd)


def parse_home(text: str):
    """``LAT,LON[,ALT]`` -> GeoPoint, or a FlightFileError saying what is wrong."""
    import math

    from flight.errors import FlightFileError
    from flight.geo import GeoPoint

    parts = [s.strip() for s in text.split(",")]
    try:
        vals = [float(s) for s in parts]
    except ValueError:
        raise FlightFileError(f"--home {text!r}: expected LAT,LON,ALT in degrees and metres, e.g. 47.3977,8.5456,489.4") from None
    if len(vals) not in (2, 3) or not all(math.isfinite(v) for v in vals):
        raise FlightFileError(f"--home {text!r}: expected two or three finite numbers LAT,LON[,ALT]")
    if not (-90 <= vals[0] <= 90 and -180 <= vals[1] <= 180):
        raise FlightFileError(f"--home {text!r}: latitude must be in [-90, 90] and longitude in [-180, 180]")
    return GeoPoint(vals[0], vals[1], vals[2] if len(vals) == 3 else 0.0)


def load_map(ref: str | None, doc: dict, base_dir: Path | None = None):
    """The path's map (``flight.plan_map.plan_map``): ``--map``, else the path's map_file or scene."""
    from flight.plan_map import plan_map

    return plan_map(ref, doc, base_dir)


def mission_for_path(doc: dict, home_arg: str | None, map_ref: str | None, profile, base_dir: Path | None = None):
    """(mission, where the home came from)."""
    from flight.geo import PX4_SITL_HOME
    from flight.mission import build_mission, map_home

    m = load_map(map_ref, doc, base_dir)
    geo = None
    if home_arg:
        home, source = parse_home(home_arg), "--home"
    else:
        home, geo = map_home(m, doc)
        source = "the map's georeference"
        if home is None:
            home, source = PX4_SITL_HOME, "PX4 SITL's default home (the map has no georeference)"
    return build_mission(doc, profile, home, corridor_map=m, georeference=geo), source


def export_cmd(args: argparse.Namespace) -> int:
    from flight.errors import FlightFileError
    from flight.files import export_plan, export_wpl
    from flight.profile import Profile

    src = Path(args.path)
    try:
        doc = json.loads(src.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise FlightFileError(f"cannot read {src}: {exc}") from exc
    if not isinstance(doc, dict) or "waypoints" not in doc:
        raise FlightFileError(f"{src}: not a planned path (a path.json with 'waypoints')")
    profile = Profile().with_changes(cruise_speed_m_s=args.speed, acceptance_radius_m=args.acceptance_radius,
                                     hold_s=args.hold, final_action=args.final)
    mission, source = mission_for_path(doc, args.home, args.map, profile, src.parent)
    text = json.dumps(export_plan(mission), indent=2) + "\n" if args.format == "plan" else export_wpl(mission)
    if args.output == "-":
        sys.stdout.write(text)
        return 0
    out = Path(args.output) if args.output else src.with_suffix(SUFFIX[args.format])
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    h = mission.home
    summary = {"file": str(out), "format": args.format, "items": len(mission.items),
               "home": h.as_dict(), "home_source": source}
    if args.json:
        sys.stdout.write(json.dumps(summary) + "\n")
    else:
        sys.stdout.write(f"wrote {out} ({args.format}, {len(mission.items)} mission items), home "
                         f"{h.lat:.7f}, {h.lon:.7f}, {h.alt:.2f} m from {source}\n")
    return 0
