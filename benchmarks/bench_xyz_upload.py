"""Memory of reading a big XYZ point cloud (issue 9 item 8: a 63 MB upload took the server
from 693 MB to 3.5 GB with a Python tuple per line). Writes a ~63 MB XYZ file, reads it with
``mapping.loaders.load_points`` in a fresh process and prints the peak RSS over the
interpreter's baseline (numpy/mapping imported) and the time.

    PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_xyz_upload.py [--mb 63]
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

CHILD = """
import resource, sys, time
import numpy as np
from mapping.loaders import load_points
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
pts = load_points(sys.argv[1])
dt = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(len(pts), base // 1024, peak // 1024, round(dt, 2))
"""


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mb", type=float, default=63.0)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "scan.xyz"
        n = int(a.mb * 1e6 / 20.7)  # "12.345 67.891 1.234\n": 20.7 bytes a line on average
        rng = np.random.default_rng(0)
        np.savetxt(f, rng.uniform(0, 100, (n, 3)), fmt="%.3f")
        size = f.stat().st_size / 1e6
        out = subprocess.run([sys.executable, "-c", CHILD, str(f)], capture_output=True, text=True, check=True,
                             cwd=Path(__file__).resolve().parent.parent).stdout.split()
    pts, base, peak, dt = int(out[0]), int(out[1]), int(out[2]), float(out[3])
    print(f"XYZ {size:.1f} MB, {pts:,} points: peak RSS {peak} MB (baseline {base} MB, +{peak - base} MB), "
          f"{dt:.1f} s; the points themselves are {pts * 24 / 1e6:.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
