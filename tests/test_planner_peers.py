"""Third-party optimisers on the planner's problem: the leg as a pymoo Problem, the tube
encoding's sane random samples, every peer of ``corridor bench --peers`` and the docs examples."""
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from cli.main import main
from mapping import Map
from planner import RouteProblem
from planner.peers import run_peers
from planner.reference import ReferenceCache
from planner.thirdparty import TubeEncoding, pymoo_problem

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"


def corridor_map():
    """12 x 4 x 3 m with a block in y < 2.5 over 5 <= x <= 7 and a pillar at x = 9."""
    return Map.from_boxes([{"min": [5, 0, 0], "max": [7, 2.5, 3]}, {"min": [9, 1.5, 0], "max": [9.4, 2.5, 3]}],
                          [[0, 0, 0], [12, 4, 3]], 0.1, name="corridor")


@pytest.fixture(scope="module")
def route():
    return RouteProblem(corridor_map(), [[1, 1, 1.5], [4, 3.2, 1.5], [8, 3.2, 1.2], [11, 1, 1.5]],
                        n_waypoints=6, safety_distance=0.4, name="corridor")


@pytest.fixture(scope="module")
def refs(route):
    return ReferenceCache(route).at(route.safety_distance)


def test_pymoo_minimize_runs_on_the_leg(route, refs):
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.problem import Problem
    from pymoo.optimize import minimize

    leg = route.legs[0]
    for enc in ("tube", "box"):
        prob = pymoo_problem(leg, enc, reference_path=refs[0].path)
        assert isinstance(prob, Problem) and prob.has_bounds() and prob.n_var == 18
        res = minimize(prob, GA(pop_size=12), ("n_gen", 3), seed=1, verbose=False)
        w = prob.decode(res.X)
        assert w.shape == (6, 3)
        assert float(res.F[0]) == pytest.approx(leg.evaluate(w[None])[0])


def test_random_samples_of_the_tube_bounds_are_paths_along_the_corridor(route, refs):
    leg = route.legs[0]
    enc = TubeEncoding.around_reference(leg, refs[0].path)
    rng = np.random.default_rng(0)
    X = rng.uniform(enc.xl, enc.xu, size=(200, enc.dim))
    W = enc.decode(X)
    assert np.allclose(enc.decode(np.zeros(enc.dim)), enc.guide)  # x = 0 is the reference
    length = lambda W: np.linalg.norm(np.diff(np.concatenate([np.broadcast_to(leg.a, (len(W), 1, 3)), W,  # noqa: E731
                                                              np.broadcast_to(leg.b, (len(W), 1, 3))], 1), axis=1), axis=2).sum(1)
    tube = length(W)
    box = length(rng.uniform(leg.xl, leg.xu, size=(200, leg.dim)).reshape(-1, 6, 3))
    assert np.median(tube) < 1.6 * refs[0].length < np.median(box)
    assert route.map.contains(W.reshape(-1, 3)).all()
    # every waypoint lies within its guide point's clearance: in the corridor, not in rock
    assert (np.linalg.norm(W - enc.guide, axis=2) <= np.sqrt(3) * enc.halfwidth[:, 0] + 1e-9).all()
    c = enc.objective(X)
    assert c.shape == (200,) and np.isfinite(c).all()
    assert enc.scipy_objective(X.T) == pytest.approx(c)


def test_every_peer_runs_on_the_same_legs_with_the_same_cost(route):
    recs = run_peers(route, runs=1, cpu_per_leg=0.05)
    by = {r["method"]: r for r in recs}
    assert set(by) == {"plan", "grid", "bitstar", "cma", "cma-plan", "de"}
    # each took its CPU share on every leg (BIT* may end sooner: when its path is provably the
    # shortest, its queue is empty and one solve returns)
    for name in ("cma", "cma-plan", "de"):
        assert by[name]["cpu_s"] >= 0.9 * 0.05 * route.n_legs
    for r in recs:
        assert isinstance(r["feasible"], bool) and np.isfinite(r["cost"]) and r["length"] > 0
    assert by["plan"]["cost"] <= by["grid"]["cost"] + 1e-9
    assert by["cma"]["cost"] <= by["grid"]["cost"] + 1e-9  # started at the reference, keeps its best
    assert by["bitstar"]["feasible"] and by["bitstar"]["min_clearance"] >= route.uav_radius
    assert by["cma-plan"]["cost"] <= by["plan"]["cost"] + 1e-9  # started at the plan, keeps its best


@pytest.mark.timeout(120)
def test_bitstar_returns_on_a_leg_whose_end_point_is_inside_the_safety_distance():
    """Issue 19: OMPL's solve came back at once on an invalid goal and the CPU-time loop called it
    forever. The end point here is 0.35 m from the block's face, inside l = 0.5 m: BIT* accepts
    the UAV radius near it, finds a clear path and ends within its CPU share (pytest-timeout
    fails the test instead of hanging the run if it does not)."""
    end = [6.0, 2.85, 1.5]
    route = RouteProblem(corridor_map(), [[1, 3.2, 1.5], end], n_waypoints=6, safety_distance=0.5, name="corridor")
    assert route.uav_radius < float(route.map.clearance(np.array([end]))[0]) < route.safety_distance
    recs = run_peers(route, methods=["bitstar"], runs=1, cpu_per_leg=0.3)
    assert recs[0]["unsolved_legs"] == 0 and recs[0]["feasible"]
    assert recs[0]["min_clearance"] >= route.uav_radius


def _example(name):
    sys.path.insert(0, str(EXAMPLES))
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_docs_examples_run(route, refs):
    leg, ref = route.legs[0], refs[0].path
    for w in (_example("peer_pymoo").solve(leg, ref, generations=2),
              _example("peer_cma").solve(leg, ref, iterations=3),
              _example("peer_scipy_de").solve(leg, ref, maxiter=2),
              _example("peer_ompl_bitstar").solve(route.map, leg, seconds=0.1)):
        assert w.shape == (6, 3) and np.isfinite(leg.evaluate(w[None])[0])


def test_corridor_bench_peers_writes_the_table(tmp_path, capsys):
    out = tmp_path / "peers"
    assert main(["bench", "--peers", "--scenes", "scene1", "--runs", "1", "--peer-cpu", "0.02",
                 "--peer-methods", "plan", "grid", "cma", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "| plan |" in text and "| grid |" in text and "| cma |" in text
    doc = json.loads((out / "peers.json").read_text())
    costs = {r["method"]: r["cost"] for r in doc["records"]}
    assert costs["plan"] <= costs["grid"] + 1e-9
    assert main(["bench", "--peers", "--peer-methods", "astar", "--out", str(tmp_path / "x")]) == 2
