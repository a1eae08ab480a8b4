"""A running flight's live series (``GET /flights/{id}/series``, asked every ``TRACK_EVERY_S``
by each watching page): CPU seconds of N consecutive reads of a growing tlog, the tlog read
whole each time (``--whole``, the code before session 13) or followed (``TlogFollower``).

    .venv/bin/python benchmarks/bench_live_series.py                # followed, 20 reads
    .venv/bin/python benchmarks/bench_live_series.py --whole
    .venv/bin/python benchmarks/bench_live_series.py --tlog missions/flights/px4-sih/zigzag_1p5/flight.tlog

The tlog: a recording repeated to ~16 MB (a long flight); the first read sees 10 MB, each next
one 250 KB more. The plan: scene2's path (the series' figures mean nothing for another
recording; the cost is the same).
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from flight.tlog import read_tlog  # noqa: E402 (after the path insert)
from service import flight_series as fs  # noqa: E402

SCENE2 = ROOT / "missions" / "flights" / "scene2"


class _Store:
    def __init__(self, plan: dict[str, Any]) -> None:
        self.plan = plan

    def get_plan(self, _plan_id: str) -> dict[str, Any]:
        return self.plan


class _Maps:
    def load(self, map_id: str) -> Any:
        raise KeyError(map_id)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--whole", action="store_true", help="read the whole tlog every time (before)")
    ap.add_argument("--reads", type=int, default=20)
    ap.add_argument("--tlog", type=Path, default=SCENE2 / "flight.tlog")
    args = ap.parse_args()
    one = args.tlog.read_bytes()
    data = one * (16_000_000 // len(one) + 1)
    store = _Store({"result": json.loads((SCENE2 / "path.json").read_text()), "map_id": "scene2"})
    if args.whole:
        fs._FOLLOWERS.flight = read_tlog  # type: ignore[method-assign]
    d = Path(tempfile.mkdtemp(prefix="bench-live-series-"))
    try:
        row = {"id": "f", "status": "running", "out_dir": str(d), "plan_id": "p", "request": {}}
        tlog, at = d / "flight.tlog", 10_000_000
        tlog.write_bytes(data[:at])
        cpu: list[float] = []
        wall0 = time.perf_counter()
        for _ in range(args.reads):
            c0 = time.process_time()
            out = fs.series(row, store, _Maps(), 400)
            cpu.append(time.process_time() - c0)
            with tlog.open("ab") as f:
                f.write(data[at:at + 250_000])
            at += 250_000
        print(f"{'whole' if args.whole else 'followed'}: {args.reads} reads of {args.tlog.parent.name}'s tlog repeated, growing "
              f"10.0 -> {(at - 250_000) / 1e6:.2f} MB: {sum(cpu):.2f} CPU-s, first {cpu[0]:.2f}, later ones "
              f"{sum(cpu[1:]) / max(1, len(cpu) - 1):.3f} each; wall {time.perf_counter() - wall0:.1f} s "
              f"({out.note}, {len(out.flown)} points)")
    finally:
        shutil.rmtree(d, ignore_errors=True)


if __name__ == "__main__":
    main()
