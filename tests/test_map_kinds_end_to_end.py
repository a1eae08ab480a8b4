"""Every map kind end to end, as a user runs it from the command line: plan -> mission export
(.plan, WPL) -> fly on the built-in vehicle -> tracking report (with the flown clearance against
the map) -> replay of the recorded tlog.

The kinds: a shipped dense scene (``scene1``), a sparse map file (``mapping.SparseMap`` saved as
``corridor-map-sparse/1``: an L-bend corridor) and a user's own scan (a PLY point cloud of the same
corridor, voxelised on load, whose void behind the walls must not count as free space). Before the
map interface, the sparse map failed at export and fly (``clearance("linear")`` raised), and the
scan could not be flown (the path named the map ``tunnel``, not its file)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _corridors import L_BEND_BOUNDS as BOUNDS
from _corridors import L_BEND_SOLID as SOLID

from mapping import Map, SparseMap
from mapping.interface import CorridorMap

ROOT = Path(__file__).resolve().parent.parent

# start, inspection point and end in the L-bend (tests/_corridors.py): planned dense, sparse, from a cloud
START, POINT, END = [3.0, 2.5, 1.6], [20.0, 2.5, 2.0], [27.5, 15.0, 1.6]


def corridor_cloud() -> np.ndarray:
    """The corridor's occupied voxel centres, jittered within their voxels (a scan's points)."""
    m = Map.from_boxes(SOLID, BOUNDS, 0.1)
    pts = m.grid.occupied_centres()
    return pts + np.random.default_rng(3).uniform(-0.04, 0.04, pts.shape)


def write_ply(path: Path, pts: np.ndarray) -> Path:
    head = f"ply\nformat ascii 1.0\nelement vertex {len(pts)}\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    path.write_text(head + "\n".join(f"{x:.4f} {y:.4f} {z:.4f}" for x, y, z in pts) + "\n")
    return path


def corridor(*args: str, cwd: Path) -> dict | str:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    r = subprocess.run([sys.executable, "-m", "cli.main", *args], cwd=cwd, env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, f"corridor {' '.join(args)} exited {r.returncode}:\n{r.stdout[-2000:]}\n{r.stderr[-4000:]}"
    return json.loads(r.stdout) if "--json" in args else r.stdout


def points_args() -> list[str]:
    fmt = lambda p: ",".join(str(v) for v in p)  # noqa: E731
    return ["--start", fmt(START), "--points", fmt(POINT), "--end", fmt(END)]


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> dict:
    d = tmp_path_factory.mktemp("kinds")
    cloud = corridor_cloud()
    sparse = SparseMap.from_points(cloud, 0.1, seeds=np.array([START, POINT, END]), name="lbend")
    return {"dense": (["scene1"], None),
            "sparse": ([str(sparse.save(d / "lbend-sparse.npz")), *points_args()], SparseMap),
            "uploaded": ([str(write_ply(d / "tunnel.ply", cloud)), *points_args()], Map)}


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["dense", "sparse", "uploaded"])
def test_plan_export_fly_report_replay(kind, sources, tmp_path):
    src, cls = sources[kind]
    plan = corridor("plan", *src, "--population", "20", "--iterations", "20", "--waypoints", "8", "--json",
                    "--out", str(tmp_path / "p"), cwd=ROOT)
    assert plan["feasible"], plan["breakdown"]
    assert all(leg["feasible"] for leg in plan["legs"]), plan["legs"]
    path_json = tmp_path / "p" / "path.json"
    doc = json.loads(path_json.read_text())
    if cls is not None:  # a map file or scan: the plan keeps the map it was planned on beside it
        assert doc["map_file"] == "map.npz"
        m = Map.load(tmp_path / "p" / doc["map_file"])
        assert isinstance(m, cls) and m.restricted

    for fmt, first in (("plan", '"fileType": "Plan"'), ("wpl", "QGC WPL 110")):
        out = tmp_path / f"mission.{fmt}"
        corridor("mission", "export", str(path_json), "--format", fmt, "--output", str(out), cwd=ROOT)
        assert first in out.read_text()

    rep = corridor("fly", str(path_json), "--speedup", "40", "--json", "--out", str(tmp_path / "f"), cwd=ROOT)
    assert rep["completed"], rep["end"]
    assert rep["inspection_points_reached"]
    clear = rep["clearance"]
    assert clear is not None, "the report measured no clearance: the map was not found"
    assert clear["min_m"] >= doc["uav_radius"], clear
    assert rep["anchor"]["start_floor_z"] == pytest.approx(0.5 if cls is not None else rep["anchor"]["start_floor_z"])

    rp = corridor("replay", str(tmp_path / "f" / "flight.tlog"), "--plan", str(path_json), "--json",
                  "--out", str(tmp_path / "r"), cwd=ROOT)
    assert rp["clearance"] is not None
    assert rp["clearance"]["min_m"] == pytest.approx(clear["min_m"], abs=0.05)
    assert rp["cross_track"]["max_m"] == pytest.approx(rep["cross_track"]["max_m"], abs=0.05)


@pytest.mark.parametrize("kind", ["dense", "sparse"])
def test_every_map_kind_answers_the_interface(kind):
    """The dense and the sparse form of the same corridor answer every CorridorMap query alike:
    clearance in both interpolation modes, the floor under a point, components, leg fields."""
    dense = Map.from_boxes(SOLID, BOUNDS, 0.1).for_mission(np.array([START, POINT, END]))
    m: CorridorMap = dense if kind == "dense" else SparseMap.from_dense(dense, np.array([START, POINT, END]))
    rng = np.random.default_rng(5)
    pts = np.vstack([rng.uniform([1.2, 1.2, 0.6], [28.8, 3.8, 3.4], (200, 3)),
                     rng.uniform([26.2, 4.5, 0.6], [28.8, 18.8, 3.4], (200, 3))])
    ref_n, ref_l = dense.clearance(pts, "nearest"), dense.clearance(pts, "linear")
    cap = 2.0 - 0.05  # the sparse map's default cap, less half a voxel
    np.testing.assert_allclose(np.minimum(m.clearance(pts, "nearest"), cap), np.minimum(ref_n, cap), atol=1e-5)
    np.testing.assert_allclose(np.minimum(m.clearance(pts, "linear"), cap), np.minimum(ref_l, cap), atol=1e-4)
    assert m.floor_below(np.array(START)) == pytest.approx(0.5)
    assert m.floor_below(np.array(END)) == pytest.approx(0.5)
    assert (m.components(np.array([START, POINT, END])) > 0).all()
    assert m.components(np.array([[6.0, 13.0, 2.0]]))[0] == 0  # behind the wall: not reachable
    lf = m.leg_field(np.array(START) - 3, np.array(POINT) + 3, 0.5)
    assert lf.origin.shape == (3,)
    assert (lf.dense is None) == (kind == "sparse")
