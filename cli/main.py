"""Entry point of the ``corridor`` console script.

Each subcommand group lives in its own module exposing ``register(subparsers)``; the parser it
adds sets ``func(args) -> int``. Modules are imported lazily by name so that ``corridor map``
does not pay for importing FastAPI or MAVSDK.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from cli.common import fail

# subcommand -> module that registers it
COMMANDS = {
    "map": "cli.map_cmd",
    "plan": "cli.plan_cmd",
    "bench": "cli.bench_cmd",
    "fly": "cli.fly_cmd",
    "sim": "cli.sim_cmd",
    "replay": "cli.replay_cmd",
    "serve": "cli.serve_cmd",
    "mission": "cli.mission_cmd",
}


def _version() -> str:
    """The installed distribution's version (what pip shows), else the source tree's."""
    try:
        from importlib.metadata import PackageNotFoundError, version

        return version("corridor-planner")
    except PackageNotFoundError:  # running from a checkout that was never installed
        from service import __version__

        return __version__


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="corridor", description="UAV inspection path planning for urban pipe corridors")
    parser.add_argument("--version", action="version", version=f"corridor {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in COMMANDS.items():
        if only and name != only:
            sub.add_parser(name, help=f"(run 'corridor {name} --help')")
            continue
        importlib.import_module(module).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    first = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(first if first in COMMANDS else None)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0 if not argv else 2
    from flight.errors import FlightError
    from mapping.errors import MapError
    from planner.errors import PlanError

    errors = (MapError, PlanError, FlightError)
    try:
        return int(args.func(args) or 0)
    except errors as exc:
        return fail(str(exc))
    except KeyboardInterrupt:
        return fail("interrupted", 130)


if __name__ == "__main__":
    sys.exit(main())
