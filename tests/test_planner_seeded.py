"""The product's plan starts from the grid reference path and never ends worse than it:
seed resampling, elitism of every algorithm, the joined-cost guard, ``--algorithm grid``,
the stall termination and ``corridor plan --json`` on a scene."""
import json

import numpy as np
import pytest
from _corridors import BLOCK_AND_PILLAR_FIXED as FIXED
from _corridors import block_and_pillar_map as corridor_map

from cli.main import main
from planner import ALGORITHMS, RouteProblem, get_algorithm, plan_route
from planner.reference import ReferenceCache
from planner.seeding import leg_seeds, resample_polyline


@pytest.fixture(scope="module")
def route():
    return RouteProblem(corridor_map(), FIXED, n_waypoints=6, safety_distance=0.4, name="corridor")


def _on_polyline(p, poly, tol=1e-9):
    a, b = poly[:-1], poly[1:]
    d = b - a
    t = np.clip(((p - a) * d).sum(1) / (d * d).sum(1), 0, 1)
    return np.min(np.linalg.norm(a + t[:, None] * d - p, axis=1)) < tol


def test_resampling_keeps_every_corner_and_stays_on_the_polyline():
    poly = np.array([[0, 0, 0], [4, 0, 0], [4, 1, 0], [4, 1, 3.0]])
    w = resample_polyline(poly, 7)
    assert w.shape == (7, 3)
    for corner in poly[1:-1]:
        assert np.any(np.all(np.isclose(w, corner), axis=1)), corner
    assert all(_on_polyline(p, poly) for p in w)
    arc = np.linalg.norm(np.diff(np.vstack([poly[:1], w, poly[-1:]]), axis=0), axis=1)
    assert arc.sum() == pytest.approx(8.0)  # the same path, not a shortcut
    assert arc.max() <= 4.0 / 3 + 1e-9  # the 4 m segment got its share of the points
    many = resample_polyline(np.vstack([poly, [[5, 1, 3], [5, 2, 3], [6, 2, 3], [6, 3, 3]]]), 3)
    assert many.shape == (3, 3)  # more corners than waypoints: equal arc length


def test_seeds_are_the_reference_path_and_the_clear_chord(route):
    refs = ReferenceCache(route).at(route.safety_distance)
    for leg, ref in zip(route.legs, refs, strict=True):
        s = leg_seeds(leg, ref.path)
        assert s.shape[1:] == (leg.n_waypoints, 3) and 1 <= len(s) <= 2
        assert all(_on_polyline(p, ref.path) for p in s[0])
    # leg 1 (4, 3.2) -> (8, 3.2) runs beside the block: the chord is clear, it is the reference
    assert len(leg_seeds(route.legs[1], refs[1].path)) == 1


@pytest.mark.parametrize("name", [a for a in ALGORITHMS if a != "grid"])
def test_every_algorithm_ends_no_worse_than_its_seeds(route, name):
    leg = route.legs[0]
    refs = ReferenceCache(route).at(route.safety_distance)
    seeds = leg_seeds(leg, refs[0].path)
    seed_cost = leg.evaluate(seeds).min()
    r = get_algorithm(name)(leg, 16, 4, np.random.default_rng(0), seeds=seeds)
    assert r.best_cost <= seed_cost
    assert r.evaluations == 16 * 4 and r.extra["seed_evaluations"] == len(seeds)  # seeds: outside the budget
    assert r.extra["seed_costs"] == pytest.approx(leg.evaluate(seeds).tolist())
    # without seeds a tiny budget lands far above the reference (what seeding buys)
    plain = get_algorithm(name)(leg, 16, 4, np.random.default_rng(0))
    assert plain.evaluations == 16 * 4 and plain.best_cost > seed_cost


def test_the_plan_never_costs_more_than_the_grid_path(route):
    grid = plan_route(route, "grid", lower_bound=False)
    assert grid.algorithm == "grid" and grid.feasible
    refs = ReferenceCache(route).at(route.safety_distance)
    for k, ref in enumerate(refs):  # the grid plan is the reference path, corner for corner
        seg = grid.path[grid.fixed_index[k]:grid.fixed_index[k + 1] + 1]
        assert all(_on_polyline(p, ref.path, 1e-6) for p in seg)
    for seed in range(3):
        for alg in ("gspsode", "pso", "aco"):  # whatever the optimiser and its luck
            r = plan_route(route, alg, population=8, iterations=3, seed=seed, lower_bound=False)
            assert r.settings["init"] == "seeded"
            assert r.cost <= grid.cost + 1e-9 and r.feasible
            assert r.cost == pytest.approx(r.breakdown["cost"])
    rand = plan_route(route, "gspsode", population=8, iterations=3, seed=0, lower_bound=False, init="random")
    assert rand.cost > grid.cost  # the paper's random start at that budget does not get there


def test_stall_ends_a_seeded_leg_early_and_says_why(route):
    leg = route.legs[1]  # a clear chord: nothing to improve
    seeds = leg_seeds(leg, None)
    r = get_algorithm("gspsode")(leg, 16, 200, np.random.default_rng(0), seeds=seeds, stall=5)
    assert len(r.curve) < 200 and not r.stopped
    assert "no improvement in 5 iterations" in r.message
    full = get_algorithm("gspsode")(leg, 16, 10, np.random.default_rng(0))
    assert len(full.curve) == 10 and full.message.startswith("evaluation budget used")
    p = plan_route(route, "gspsode", 16, 200, seed=0, lower_bound=False, stall="auto")  # corridor plan's default
    assert p.settings["stall"] == 20 and all("no improvement" in leg["message"] for leg in p.legs)
    assert plan_route(route, "gspsode", 16, 3, seed=0, lower_bound=False, init="random", stall="auto").settings["stall"] is None
    assert plan_route(route, "gspsode", 16, 25, seed=0, lower_bound=False).legs[0]["iterations"] == 25  # library default: whole budget


@pytest.mark.slow
def test_corridor_plan_on_a_scene_costs_no_more_than_its_grid_path(tmp_path, capsys):
    assert main(["plan", "scene1", "--json", "--out", str(tmp_path / "g"), "--algorithm", "grid"]) == 0
    grid = json.loads(capsys.readouterr().out)
    assert main(["plan", "scene1", "--json", "--out", str(tmp_path / "p")]) == 0
    plan = json.loads(capsys.readouterr().out)
    assert plan["init"] == "seeded" and plan["algorithm"] == "gspsode"
    assert plan["feasible"] and plan["cost"] <= grid["cost"] + 1e-9
    assert plan["min_clearance"] >= 0.25
    doc = json.loads((tmp_path / "p" / "path.json").read_text())
    assert doc["cost"] == plan["cost"] and doc["cost_legs"] >= doc["cost"] - 1e-9  # turns at points counted once
