"""PSO, GA and ACO baselines: feasible on a simple map, seeded, on budget, stoppable."""
import numpy as np
import pytest

from mapping import Map
from planner import PlanError, RouteProblem, get_algorithm
from planner.algorithms.aco import guide_probabilities
from planner.algorithms.ga import sbx, tournament_select

BASELINES = ["pso", "ga", "aco"]


@pytest.fixture(scope="module")
def box_problem():
    """A 12 x 3 x 3 m tunnel (0.2 m walls) with a block filling the lower 60 % of its height at
    x = 5.5..6.5 across the full width: the straight line from start to end hits it, so a path
    must climb over it."""
    b = np.array([[0, 0, 0], [12.0, 3.0, 3.0]])
    boxes = [{"min": [0, 0, 0], "max": [12, 3, 0.2]}, {"min": [0, 0, 2.8], "max": [12, 3, 3]},
             {"min": [0, 0, 0], "max": [12, 0.2, 3]}, {"min": [0, 2.8, 0], "max": [12, 3, 3]},
             {"min": [5.5, 0, 0], "max": [6.5, 3, 1.8]}]
    m = Map.from_boxes(boxes, b, 0.1, name="box")
    return RouteProblem(m, [[1.0, 1.5, 1.2], [11.0, 1.5, 1.2]], n_waypoints=8, safety_distance=0.4,
                        uav_radius=0.2)


@pytest.mark.parametrize("name", BASELINES)
def test_reaches_a_feasible_path_on_a_simple_map(box_problem, name):
    leg = box_problem.legs[0]
    assert not leg.breakdown(leg.straight_line())["feasible"]  # the chord goes through the block
    r = get_algorithm(name)(leg, 40, 40, np.random.default_rng(1))
    b = leg.breakdown(r.best_w)
    assert b["feasible"], (name, b)
    assert b["min_clearance"] >= leg.uav_radius
    assert r.best_cost == pytest.approx(leg.evaluate(r.best_w[None])[0])
    # it climbed over the block, and is not absurdly long (the chord is 10 m)
    assert r.best_w[:, 2].max() > 1.8 + 0.2 and b["length"] < 15.0
    # budget: P x I evaluations, one curve point per iteration, never getting worse
    assert r.evaluations == 40 * 40 and len(r.curve) == 40
    assert np.all(np.diff(r.curve) <= 0) and r.curve[-1] == r.best_cost


@pytest.mark.parametrize("name", BASELINES)
def test_seeded_runs_are_reproducible_bit_for_bit(box_problem, name):
    leg = box_problem.legs[0]
    run = get_algorithm(name)
    r1 = run(leg, 12, 6, np.random.default_rng(7))
    r2 = run(leg, 12, 6, np.random.default_rng(7))
    r3 = run(leg, 12, 6, np.random.default_rng(8))
    assert np.array_equal(r1.best_w, r2.best_w) and r1.curve == r2.curve
    assert not np.array_equal(r1.best_w, r3.best_w)


@pytest.mark.parametrize("name", BASELINES)
def test_callback_stops_between_iterations_and_bad_params_fail(box_problem, name):
    leg = box_problem.legs[0]
    seen = []

    def cb(it, best):
        seen.append((it, best))
        return it == 3

    r = get_algorithm(name)(leg, 10, 20, np.random.default_rng(0), callback=cb)
    assert r.stopped and len(r.curve) == 3 and r.evaluations == 30
    assert [s[0] for s in seen] == [1, 2, 3]
    with pytest.raises(PlanError, match="unknown parameter"):
        get_algorithm(name)(leg, 10, 5, np.random.default_rng(0), params={"no_such_knob": 1})
    with pytest.raises(PlanError, match="init"):
        get_algorithm(name)(leg, 10, 5, np.random.default_rng(0), params={"init": "nowhere"})


def test_ga_operators():
    rng = np.random.default_rng(0)
    cost = np.array([5.0, 1.0, 3.0, 9.0])
    winners = tournament_select(cost, 2000, 2, rng)
    counts = np.bincount(winners, minlength=4)
    # binary tournament with replacement: the best wins every tournament it enters (7/16), the
    # worst only when drawn twice (1/16)
    assert counts[1] / 2000 == pytest.approx(7 / 16, abs=0.03)
    assert counts[3] / 2000 == pytest.approx(1 / 16, abs=0.02)
    assert counts[1] > counts[2] > counts[0] > counts[3]
    p1, p2 = rng.normal(size=(50, 8, 3)), rng.normal(size=(50, 8, 3))
    c1, c2 = sbx(p1, p2, 15.0, rng)
    assert np.allclose(c1 + c2, p1 + p2)  # SBX keeps each gene pair's mean
    assert not np.allclose(c1, p1)


def test_aco_guide_probabilities_follow_rank_and_alpha():
    cost = np.linspace(10, 20, 50)
    p1 = guide_probabilities(cost, alpha=1.0, beta=1.0, q=0.5)
    p10 = guide_probabilities(cost, alpha=10.0, beta=1.0, q=0.5)
    assert p1.sum() == pytest.approx(1) and p10.sum() == pytest.approx(1)
    assert np.all(np.diff(p10) < 0)  # better rank, more pheromone
    assert p10[0] > p1[0] and p10[-1] < p1[-1]  # alpha = 10 concentrates on the best paths
