"""SPSO, DE and GSPSODE: the spherical encoding, Nash bargaining, budgets, stopping,
reproducibility, and that each reaches a feasible path around an obstacle."""
import math

import numpy as np
import pytest
from scipy.optimize import differential_evolution

from mapping import Map
from planner import PlanError, RouteProblem, get_algorithm
from planner.algorithms import ALGORITHMS
from planner.algorithms.base import Tracker, mirror
from planner.algorithms.de import distinct_indices
from planner.algorithms.gspsode import nash_bargain
from planner.encoding import cartesian_to_spherical, spherical_bounds, spherical_to_cartesian

MINE = ["spso", "de", "gspsode"]


@pytest.fixture(scope="module")
def detour_leg():
    """A 12 m corridor, 4 m wide; a block fills y < 2.5 over 5 <= x <= 7, so the straight line is
    blocked and the path has to swerve into the 1.5 m gap."""
    m = Map.from_boxes([{"min": [5, 0, 0], "max": [7, 2.5, 3]}], [[0, 0, 0], [12, 4, 3]], 0.1)
    return RouteProblem(m, [[1, 1, 1.5], [11, 1, 1.5]], n_waypoints=8, safety_distance=0.4).legs[0]


def test_spherical_to_cartesian_by_hand():
    S = np.array([[2.0, 0.0, 0.0],               # 2 m east
                  [1.0, math.pi / 2, 0.3],       # 1 m straight up (azimuth irrelevant)
                  [math.sqrt(2), 0.0, math.pi / 4],  # 1 m east + 1 m north
                  [2.0, -math.pi / 6, math.pi]])  # west and down: horizontal sqrt(3), down 1
    W = spherical_to_cartesian(S, [1.0, 2.0, 3.0])
    expected = np.array([[3, 2, 3], [3, 2, 4], [4, 3, 4], [4 - math.sqrt(3), 3, 3]])
    np.testing.assert_allclose(W, expected, atol=1e-12)
    np.testing.assert_allclose(cartesian_to_spherical(W, [1, 2, 3])[[0, 2, 3]], S[[0, 2, 3]], atol=1e-12)


def test_spherical_round_trip_and_bounds_centred_on_the_leg():
    rng = np.random.default_rng(1)
    S = rng.uniform([0, -1.5, -3], [2, 1.5, 3], (10, 7, 3))
    S2 = cartesian_to_spherical(spherical_to_cartesian(S, [0, 0, 0]), [0, 0, 0])
    np.testing.assert_allclose(spherical_to_cartesian(S2, [0, 0, 0]), spherical_to_cartesian(S, [0, 0, 0]), atol=1e-12)
    lo, hi = spherical_bounds([0, 0, 0], [0, 10, 0], 4)  # a leg due north
    assert lo.shape == hi.shape == (4, 3)
    assert (lo[:, 2] + hi[:, 2]) / 2 == pytest.approx(math.pi / 2)  # azimuth centred on north
    assert (lo[:, 1] + hi[:, 1]) / 2 == pytest.approx(0.0)
    assert lo[0, 0] == 0 and hi[0, 0] == pytest.approx(2 * 10 / 5)
    lo, hi = spherical_bounds([0, 0, 0], [1, 0, -10], 4)  # steep descent: elevation clipped
    assert lo[0, 1] == pytest.approx(-math.pi / 2) and hi[0, 1] < 0


def test_nash_bargaining_picks_the_largest_product_of_gains():
    # v = (10, 10): gains g1 = (0, 2, 1), g2 = (-2, 3, -1); only M2[1] is rational; 2 * 3 wins
    assert nash_bargain([10, 8, 9], [12, 7, 11], 10, 10) == (1, 1)
    # nobody beats the disagreement point: keep it (Eq. 18)
    assert nash_bargain([11, 12], [13], 10, 10) == (-1, -1)
    # only player 1 improves: player 2 keeps v2, player 1 takes its largest gain (ties of the
    # zero product broken by the sum of gains)
    assert nash_bargain([9, 8], [12], 10, 10) == (1, -1)
    # swapped disagreement point: v1 = 5, v2 = 20; M1[0] is worse than v1 -> irrational
    assert nash_bargain([6, 4], [19, 25], 5, 20) == (1, 0)
    # the product, not the sum: gains (3, 1) -> 3 vs (2, 2) -> 4 would need a non-separable set;
    # here every pair is allowed, so the best of each side wins
    assert nash_bargain([7, 8], [9, 8], 10, 10) == (0, 1)
    # ties of the product: earliest iteration
    assert nash_bargain([8, 8], [9, 9], 10, 10) == (0, 0)


def test_distinct_indices_and_mirror():
    r = distinct_indices(5, 3, np.random.default_rng(0))
    rows = np.arange(5)
    for j in range(3):
        assert not np.any(r[:, j] == rows)
    assert all(len(set(row)) == 3 for row in r.tolist())
    with pytest.raises(PlanError):
        distinct_indices(3, 3, np.random.default_rng(0))
    x, v = mirror(np.array([-1.0, 5.0, 12.0, 30.0]), np.zeros(4), np.full(4, 10.0), np.ones(4))
    assert x.tolist() == [1.0, 5.0, 8.0, 0.0] and v.tolist() == [-1, 1, -1, -1]


def test_registry_is_lazy_and_rejects_unknown_names():
    assert set(ALGORITHMS) == {"gspsode", "spso", "de", "pso", "ga", "aco", "grid"}
    assert get_algorithm("GSPSODE") is get_algorithm("gspsode")
    with pytest.raises(PlanError, match="unknown algorithm"):
        get_algorithm("simulated-annealing")


@pytest.mark.parametrize("name", MINE)
def test_budget_curve_and_reproducibility(detour_leg, name):
    run = get_algorithm(name)
    before = detour_leg.n_evaluated
    calls = []
    r = run(detour_leg, 16, 12, np.random.default_rng(3), callback=lambda it, c: calls.append((it, c)))
    assert r.evaluations == 16 * 12 == detour_leg.n_evaluated - before
    assert len(r.curve) == 12 and [c[0] for c in calls] == list(range(1, 13))
    assert all(b <= a for a, b in zip(r.curve, r.curve[1:], strict=False))  # best so far never rises
    assert r.curve[-1] == r.best_cost == pytest.approx(detour_leg.evaluate(r.best_w))
    assert r.best_w.shape == (8, 3) and not r.stopped
    again = run(detour_leg, 16, 12, np.random.default_rng(3))
    assert np.array_equal(again.best_w, r.best_w) and again.curve == r.curve
    other = run(detour_leg, 16, 12, np.random.default_rng(4))
    assert not np.array_equal(other.best_w, r.best_w)


@pytest.mark.parametrize("name", MINE)
def test_callback_stops_between_iterations(detour_leg, name):
    r = get_algorithm(name)(detour_leg, 16, 50, np.random.default_rng(0), callback=lambda it, c: it >= 3)
    assert r.stopped and len(r.curve) == 3 and r.evaluations == 3 * 16


@pytest.mark.parametrize("name", MINE)
def test_reaches_a_feasible_path_around_the_obstacle(detour_leg, name):
    assert not detour_leg.breakdown(detour_leg.straight_line())["feasible"]  # the chord is blocked
    r = get_algorithm(name)(detour_leg, 60, 80, np.random.default_rng(0))
    bd = detour_leg.breakdown(r.best_w)
    assert bd["feasible"], bd
    assert bd["min_clearance"] >= detour_leg.uav_radius
    path = np.vstack([detour_leg.a, r.best_w, detour_leg.b])
    assert path[:, 1].max() > 2.5  # it went through the gap
    assert bd["length"] < 1.5 * 10  # and did not wander


def test_gspsode_rounds_and_parameters(detour_leg):
    run = get_algorithm("gspsode")
    r = run(detour_leg, 16, 21, np.random.default_rng(0), params={"n_round": 5})
    assert r.extra["rounds"] == 4  # 20 iterations after the initial one, 5 per round
    assert len(r.extra["bargains"]) == 4
    with pytest.raises(PlanError, match="unknown parameter"):
        run(detour_leg, 16, 5, np.random.default_rng(0), params={"n_rounds": 5})
    with pytest.raises(PlanError, match="n_round"):
        run(detour_leg, 16, 5, np.random.default_rng(0), params={"n_round": 0})
    with pytest.raises(PlanError, match="population"):
        run(detour_leg, 6, 5, np.random.default_rng(0))


@pytest.mark.parametrize("name", MINE)
def test_bad_budgets_are_plan_errors(detour_leg, name):
    run = get_algorithm(name)
    for pop, it in ((3, 10), (16, 0), (16.5, 10), (True, 10)):
        with pytest.raises(PlanError):
            run(detour_leg, pop, it, np.random.default_rng(0))


def test_tracker_refuses_to_exceed_the_budget(detour_leg):
    tr = Tracker(detour_leg, 4, 2)
    tr.evaluate(detour_leg.random_cartesian(8, np.random.default_rng(0)))
    with pytest.raises(RuntimeError, match="budget"):
        tr.evaluate(detour_leg.random_cartesian(1, np.random.default_rng(0)))


def test_de_on_cartesian_encoding_also_works(detour_leg):
    r = get_algorithm("de")(detour_leg, 20, 10, np.random.default_rng(0), params={"encoding": "cartesian"})
    assert r.evaluations == 200 and np.all(r.best_w >= detour_leg.box[0]) and np.all(r.best_w <= detour_leg.box[1])


def test_scipy_differential_evolution_runs_on_the_problem_objective(detour_leg):
    res = differential_evolution(detour_leg.scipy_objective, detour_leg.scipy_bounds, vectorized=True,
                                 updating="deferred", maxiter=15, popsize=6, seed=0, polish=False, tol=0)
    assert res.x.shape == (detour_leg.dim,)
    assert res.fun == pytest.approx(detour_leg.evaluate_flat(res.x))
    assert np.isfinite(res.fun)
