"""``corridor sim``: run the built-in MAVLink vehicle in the foreground (Ctrl-C stops it). It
sends to the ground-station port like PX4 SITL does (14540 by default), so any MAVLink client
(``corridor fly --vehicle udpin://0.0.0.0:14540``, QGroundControl on 14550, MAVSDK) flies it."""
from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    from flight.sim.__main__ import add_arguments

    p = sub.add_parser("sim", help="run the built-in PX4-like MAVLink vehicle (SITL without PX4)")
    add_arguments(p)
    p.set_defaults(func=sim_cmd)


def sim_cmd(args: argparse.Namespace) -> int:
    from flight.errors import FlightError
    from flight.sim.__main__ import run

    if args.speedup <= 0:
        raise FlightError(f"--speedup must be > 0, got {args.speedup}")
    if args.noise < 0:
        raise FlightError(f"--noise must be >= 0, got {args.noise}")
    return run(args)
