"""Conventions every subcommand shares: ``--out DIR`` for files, ``--json`` for one JSON summary
object on stdout (for scripts and CI), human-readable text otherwise; errors of the library
layers become one line on stderr and exit code 2, never a traceback."""
from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np


def add_common(p: argparse.ArgumentParser, out_default: str | None = None) -> None:
    p.add_argument("--out", metavar="DIR", default=out_default,
                   help="folder for the files this command writes" + (f" (default {out_default})" if out_default else ""))
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object on stdout")


def add_dust_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-dust-filter", dest="dust_filter", action="store_false",
                   help="keep every point of a point-cloud file (by default isolated points, dust in "
                        "the air, are removed before voxelising; the summary says how many)")


def out_dir(args: argparse.Namespace, default: str) -> Path:
    d = Path(args.out or default)
    d.mkdir(parents=True, exist_ok=True)
    return d


def _to_jsonable(o: Any):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def dumps(obj: Any, **kw) -> str:
    return json.dumps(obj, default=_to_jsonable, **kw)


def emit(args: argparse.Namespace, summary: dict, human: Callable[[dict], str]) -> None:
    """Print ``summary`` as JSON (``--json``) or as the text ``human(summary)`` returns."""
    if getattr(args, "json", False):
        sys.stdout.write(dumps(summary) + "\n")
    else:
        sys.stdout.write(human(summary).rstrip() + "\n")
    sys.stdout.flush()


def fail(message: str, code: int = 2) -> int:
    sys.stderr.write(f"corridor: error: {message}\n")
    return code
