"""``python -m flight.sim``: run the built-in vehicle in the foreground (``corridor sim`` too)."""
from __future__ import annotations

import argparse
import json
import signal
import sys

from flight.parent import parent_alive
from flight.sim.faults import add_fault_options


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--gcs-host", default="127.0.0.1", help="where the ground station listens (default 127.0.0.1)")
    p.add_argument("--gcs-port", type=int, default=14540, help="ground station port the vehicle sends to (PX4 SITL: 14540)")
    p.add_argument("--port", type=int, default=0, help="the vehicle's own UDP port (default: any free port; PX4 SITL uses 14580)")
    p.add_argument("--bind", default="127.0.0.1", help="address the vehicle binds to")
    p.add_argument("--link", default=None, metavar="tcpin://HOST:PORT|serial:///dev/DEVICE[:BAUD]",
                   help="speak over TCP (listen for the ground station, as ArduPilot SITL does on 5760) or a serial "
                        "port instead of UDP")
    p.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall second")
    p.add_argument("--noise", type=float, default=0.0, help="disturbance level: 0 off, 1 SIH-like (0.3-0.4 m RMS vs setpoint)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--home", default=None, help="LAT,LON,ALT of the spawn point (default PX4's Zurich home)")
    p.add_argument("--params", default=None, help="JSON object of PX4 parameter overrides")
    p.add_argument("--duration", type=float, default=None, help="stop after this many simulated seconds")
    add_fault_options(p)
    p.add_argument("--boot-checks", type=float, default=None, metavar="S",
                   help="arming checks fail for this many simulated seconds after start (default 3.6, as PX4 SIH)")
    p.add_argument("--mission-mode-checks", type=float, default=None, metavar="S",
                   help="arming checks fail for this many simulated seconds after a switch to mission mode "
                        "(default 0.11, as PX4 SIH)")
    p.add_argument("--parent-pid", type=int, default=None, help=argparse.SUPPRESS)


def run(args: argparse.Namespace) -> int:
    from flight.geo import PX4_SITL_HOME, GeoPoint
    from flight.sim.arming_checks import BOOT_CHECKS_S, MISSION_MODE_CHECKS_S, ArmingChecks
    from flight.sim.faults import Faults
    from flight.sim.server import VehicleServer

    home = PX4_SITL_HOME
    if args.home:
        try:
            lat, lon, alt = (float(v) for v in args.home.split(","))
        except ValueError:
            raise SystemExit(f"--home must be LAT,LON,ALT, got {args.home!r}") from None
        home = GeoPoint(lat, lon, alt)
    params = json.loads(args.params) if args.params else None
    faults = Faults.from_args(args)
    checks = ArmingChecks(BOOT_CHECKS_S if args.boot_checks is None else args.boot_checks,
                          MISSION_MODE_CHECKS_S if args.mission_mode_checks is None else args.mission_mode_checks)
    try:
        srv = VehicleServer(bind=(args.bind, args.port), target=(args.gcs_host, args.gcs_port), home=home,
                            speedup=args.speedup, noise=args.noise, seed=args.seed, params=params, faults=faults,
                            link=args.link, arming_checks=checks)
    except (KeyError, ValueError, OSError) as exc:
        sys.stderr.write(f"corridor sim: {exc}\n")
        return 2
    stop = {"flag": False}

    def on_signal(*_: object) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    parent = args.parent_pid
    counter = {"n": 0}

    def should_stop() -> bool:
        counter["n"] += 1
        if counter["n"] % 200 == 0 and not parent_alive(parent):
            return True
        return stop["flag"]

    where = args.link or f"udp:{args.gcs_host}:{args.gcs_port}"
    if where.startswith("tcpin://") and where.endswith(":0"):
        where = f"{where[:-2]}:{srv.port}"     # the free port it listens on
    print(f"READY port={srv.port} gcs={where} speedup={args.speedup}", flush=True)
    srv.run(duration_s=args.duration, stop=should_stop)
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m flight.sim", description="built-in MAVLink multicopter (PX4-like)")
    add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
