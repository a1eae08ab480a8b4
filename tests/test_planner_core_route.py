"""plan_route: joined path, seeds bit for bit serial vs process pool, progress and stop,
path.json, bad input; and the ``corridor plan`` command."""
import json
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from _corridors import BLOCK_AND_PILLAR_FIXED as FIXED
from _corridors import block_and_pillar_map as corridor_map

from cli.main import main
from mapping import Map
from planner import PlanError, PlanResult, RouteProblem, plan_route


@pytest.fixture(scope="module")
def route():
    return RouteProblem(corridor_map(), FIXED, n_waypoints=6, safety_distance=0.4, name="corridor")


def test_plan_route_joins_legs_and_reports(route):
    seen = []
    r = plan_route(route, "gspsode", population=24, iterations=30, seed=1, progress=lambda f, c: seen.append((f, c)),
                   init="random")
    assert r.path.shape == (1 + 3 * 7, 3)
    assert r.fixed_index == [0, 7, 14, 21]
    assert np.array_equal(r.path[r.fixed_index], np.asarray(FIXED, float))
    assert r.evaluations == 3 * 24 * 30 and len(r.curve) == 30
    # the plan's cost is F of the joined path (each turn at a fixed point once); the legs'
    # objectives (each charging that turn against the neighbouring chord) sum to cost_legs
    assert r.cost == pytest.approx(r.breakdown["cost"])
    assert r.cost_legs == pytest.approx(sum(leg["cost"] for leg in r.legs)) == pytest.approx(r.curve[-1])
    assert r.settings["init"] == "random"
    assert r.feasible and r.breakdown["min_clearance"] >= 0.25
    fracs = [f for f, _ in seen]
    assert fracs == sorted(fracs) and fracs[-1] == pytest.approx(1.0)
    assert r.lower_bound is not None and r.lower_bound >= sum(
        np.linalg.norm(np.diff(np.asarray(FIXED), axis=0), axis=1)) - 1e-6
    assert r.length >= r.lower_bound * 0.97


def test_seeded_runs_are_identical_serially_and_in_a_process_pool(route):
    # random initialisation: a different seed gives a different path (seeded plans start from
    # the same reference path and may well end on it whatever the seed)
    a = plan_route(route, "gspsode", 16, 10, seed=7, lower_bound=False, init="random")
    b = plan_route(route, "gspsode", 16, 10, seed=7, lower_bound=False, init="random")
    with ProcessPoolExecutor(2) as ex:
        c = plan_route(route, "gspsode", 16, 10, seed=7, lower_bound=False, leg_map=ex.map, init="random")
        e = plan_route(route, "gspsode", 16, 10, seed=7, lower_bound=False, leg_map=ex.map)
    assert np.array_equal(a.path, b.path) and np.array_equal(a.path, c.path)
    assert a.curve == c.curve and a.cost == c.cost
    d = plan_route(route, "gspsode", 16, 10, seed=8, lower_bound=False, init="random")
    assert not np.array_equal(a.path, d.path)
    f = plan_route(route, "gspsode", 16, 10, seed=7, lower_bound=False)  # seeded, serially and pooled
    assert np.array_equal(e.path, f.path) and e.cost == f.cost


def test_should_stop_ends_the_plan_early(route):
    calls = {"n": 0}

    def stop():
        calls["n"] += 1
        return calls["n"] > 5

    r = plan_route(route, "spso", 16, 50, seed=0, should_stop=stop, lower_bound=False)
    assert r.stopped
    assert r.evaluations < 3 * 16 * 50
    assert [leg["ran"] for leg in r.legs] == [True, False, False]
    assert r.path.shape == (22, 3)  # unplanned legs are straight chords, still a full path


def test_path_json_round_trip(route, tmp_path):
    r = plan_route(route, "de", 16, 5, seed=0, lower_bound=False)
    f = r.save(tmp_path / "path.json")
    d = json.loads(f.read_text())
    assert d["format"] == "corridor-path/1" and d["frame"] == "ENU" and d["algorithm"] == "de"
    for key in ("map", "scene", "fixed_points", "fixed_index", "waypoints", "cost", "breakdown",
                "lower_bound", "safety_distance", "uav_radius", "curve", "evaluations", "wall_s", "seed"):
        assert key in d
    back = PlanResult.load(f)
    assert np.array_equal(back.path, r.path) and back.cost == r.cost and back.breakdown == r.to_json()["breakdown"]
    d["fixed_index"] = [0, 1, 2, 3]
    with pytest.raises(PlanError, match="fixed_index|fixed_points"):
        PlanResult.from_json(d)
    with pytest.raises(PlanError, match="format"):
        PlanResult.from_json({"format": "something-else"})


def test_bad_input_is_a_plan_error():
    m = corridor_map()
    with pytest.raises(PlanError, match="inside or touching an obstacle"):
        RouteProblem(m, [[1, 1, 1.5], [6, 1, 1.5]])
    with pytest.raises(PlanError, match="outside the map"):
        RouteProblem(m, [[1, 1, 1.5], [20, 1, 1.5]])
    with pytest.raises(PlanError, match="at least two"):
        RouteProblem(m, [[1, 1, 1.5]])
    with pytest.raises(PlanError, match="same point"):
        RouteProblem(m, [[1, 1, 1.5], [1, 1, 1.5], [3, 1, 1.5]])
    with pytest.raises(PlanError, match="n_waypoints"):
        RouteProblem(m, FIXED, n_waypoints=0)
    with pytest.raises(PlanError, match="safety_distance"):
        RouteProblem(m, FIXED, safety_distance=0.1, uav_radius=0.25)
    with pytest.raises(PlanError, match="finite"):
        RouteProblem(m, [[1, 1, np.nan], [3, 1, 1.5]])
    rp = RouteProblem(m, FIXED, n_waypoints=4)
    with pytest.raises(PlanError, match="unknown algorithm"):
        plan_route(rp, "hill-climbing")
    with pytest.raises(PlanError, match="population"):
        plan_route(rp, "spso", population=3)
    with pytest.raises(PlanError, match="population"):
        plan_route(rp, "gspsode", population=7)
    with pytest.raises(PlanError, match="iterations"):
        plan_route(rp, "de", population=10, iterations=0)
    with pytest.raises(PlanError, match="seed"):
        plan_route(rp, "de", population=10, iterations=2, seed=-1)
    with pytest.raises(PlanError, match="unknown parameter"):
        plan_route(rp, "de", population=10, iterations=2, params={"cr": 0.5})


def test_corridor_plan_on_a_map_file(tmp_path, capsys):
    mf = corridor_map().save(tmp_path / "corridor.npz")
    out = tmp_path / "out"
    code = main(["plan", str(mf), "--start", "1,1,1.5", "--points", "4,3.2,1.5;8,3.2,1.2", "--end", "11,1,1.5",
                 "--safety-distance", "0.4", "--population", "16", "--iterations", "8", "--waypoints", "5",
                 "--out", str(out), "--json", "--no-lower-bound", "--init", "random"])
    assert code == 0
    s = json.loads(capsys.readouterr().out)
    for key in ("cost", "breakdown", "feasible", "length", "lower_bound", "min_clearance", "evaluations", "wall_s"):
        assert key in s
    assert s["evaluations"] == 3 * 16 * 8
    assert (out / "path.json").is_file() and (out / "path.png").stat().st_size > 10_000
    assert PlanResult.load(out / "path.json").path.shape == (1 + 3 * 6, 3)


def test_corridor_plan_errors_are_one_line(tmp_path, capsys):
    mf = corridor_map().save(tmp_path / "corridor.npz")
    assert main(["plan", str(mf), "--start", "1,1", "--end", "11,1,1.5"]) == 2
    assert "--start: entry 1" in capsys.readouterr().err
    assert main(["plan", str(mf), "--start", "6,1,1.5", "--end", "11,1,1.5", "--json"]) == 2
    assert "obstacle" in capsys.readouterr().err
    assert main(["plan", str(mf), "--end", "11,1,1.5"]) == 2
    assert "needs --start" in capsys.readouterr().err


def _walled_map():
    """Two rooms split by a solid wall at 4.5 <= x <= 5.5, and a sealed cavity (free voxels
    with walls all round, like the void behind a scanned corridor wall) in the left room."""
    boxes = [{"min": [4.5, 0, 0], "max": [5.5, 4, 3]}]
    lo, hi, t = np.array([1.0, 2.2, 0.5]), np.array([3.0, 3.8, 2.5]), 0.2  # cavity shell
    for ax in range(3):
        for side in (0, 1):
            a, b = lo.copy(), hi.copy()
            if side == 0:
                b[ax] = lo[ax] + t
            else:
                a[ax] = hi[ax] - t
            boxes.append({"min": a.tolist(), "max": b.tolist()})
    return Map.from_boxes(boxes, [[0, 0, 0], [10, 4, 3]], 0.1, name="walled")


def test_unreachable_free_space_counts_as_obstacle():
    m = _walled_map()
    inside_cavity = np.array([[2.0, 3.0, 1.5]])
    assert m.clearance(inside_cavity)[0] > 0.5  # as scanned: the cavity looks free
    rp = RouteProblem(m, [[0.5, 0.5, 1.5], [3.5, 1.0, 1.5]], n_waypoints=4, safety_distance=0.3)
    assert rp.map.clearance(inside_cavity)[0] == 0.0  # for the planner it is not
    assert rp.map.clearance(np.array([[0.5, 0.5, 1.5]]))[0] == pytest.approx(m.clearance(np.array([[0.5, 0.5, 1.5]]))[0])
    leg = rp.legs[0]
    c = leg.clearance(inside_cavity[None])  # the leg's own field agrees
    assert float(np.min(c)) == 0.0
    # the same components give the same restricted map (its distance field is computed once)
    assert RouteProblem(m, [[0.6, 0.5, 1.5], [3.4, 1.0, 1.5]], n_waypoints=4, safety_distance=0.3).map is rp.map


def test_points_in_unconnected_free_space_are_a_clear_error():
    with pytest.raises(PlanError, match="start .* and end .* are not connected through free space"):
        RouteProblem(_walled_map(), [[1, 1, 1.5], [8, 2, 1.5]], n_waypoints=4, safety_distance=0.3)
    with pytest.raises(PlanError, match="inspection point 1 .* lies in an occupied voxel"):
        RouteProblem(_walled_map(), [[1, 1, 1.5], [5, 2, 1.5], [8, 2, 1.5]], n_waypoints=4, safety_distance=0.3)
