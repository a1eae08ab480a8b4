"""The cost function (paper Eqs. 1-7) on hand-made paths, against values worked out by hand,
and the numba kernel against the pure-numpy reference."""
import math

import numpy as np
import pytest

from mapping import Map
from planner import CostWeights, PlanError, RouteProblem
from planner.problem import NONFINITE_COST, T_F2, T_MINC, T_NBAD, T_VIOL

RES = 0.1


def empty_map(size=(10.0, 4.0, 4.0)):
    return Map.from_boxes(np.zeros((0, 2, 3)), [[0, 0, 0], list(size)], RES)


def leg_of(m, a, b, n, **kw):
    return RouteProblem(m, [a, b], n_waypoints=n, **kw).legs[0]


def on_chord(a, b, n):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return a + np.arange(1, n + 1)[:, None] / (n + 1) * (b - a)


def test_straight_path_in_free_space_costs_its_length():
    leg = leg_of(empty_map(), [1, 2, 2], [9, 2, 2], 7)
    w = on_chord([1, 2, 2], [9, 2, 2], 7)
    bd = leg.breakdown(w)
    assert bd["F1"] == pytest.approx(8.0)
    assert bd["F2"] == 0.0 and bd["F3"] == pytest.approx(0.0, abs=1e-12)
    assert bd["feasible"] and bd["cost"] == pytest.approx(8.0)
    assert leg.evaluate(w) == pytest.approx(8.0)


def test_straight_path_inside_safety_distance_pays_k_per_metre():
    # floor: voxels with centre z <= 1.6 occupied (top centre 1.55). A path at z = 2.0 sits in the
    # voxel centred 2.05: centre distance 0.5, clearance 0.5 - 0.05 = 0.45 m < l = 0.5 m.
    m = Map.from_boxes([{"min": [0, 0, 0], "max": [10, 4, 1.6]}], [[0, 0, 0], [10, 4, 4]], RES)
    leg = leg_of(m, [1, 2, 2], [9, 2, 2], 7, safety_distance=0.5, uav_radius=0.25)
    w = on_chord([1, 2, 2], [9, 2, 2], 7)
    bd = leg.breakdown(w)
    assert bd["min_clearance"] == pytest.approx(0.45, abs=1e-6)
    # F2 = k * (l - c) * length = 10 * 0.05 * 8
    assert bd["F2"] == pytest.approx(4.0, rel=1e-5)
    assert bd["feasible"]
    assert bd["cost"] == pytest.approx(8.0 + 4.0, rel=1e-6)
    assert leg.evaluate(w) == pytest.approx(12.0, rel=1e-5)  # skipping kernel: same samples here


def test_l_turn_costs_a_quarter_turn():
    m = empty_map((6.0, 4.0, 4.0))
    w = np.array([[3, 1, 2], [5, 1, 2], [5, 2, 2]], float)
    leg = leg_of(m, [1, 1, 2], [5, 3, 2], 3)
    bd = leg.breakdown(w)
    assert bd["F1"] == pytest.approx(6.0)
    assert bd["turn_rad"] == pytest.approx(math.pi / 2)
    assert bd["climb_change_rad"] == pytest.approx(0.0, abs=1e-12)
    assert bd["cost"] == pytest.approx(6.0 + math.pi / 2)
    weighted = leg_of(m, [1, 1, 2], [5, 3, 2], 3, weights=CostWeights(a1=2.0, b3=0.5))
    assert weighted.evaluate(w) == pytest.approx(6.0 + 0.5 * 2.0 * math.pi / 2)


def test_climb_angle_changes_add_up():
    # climb angles of the four segments: 0, atan(1/2), 0, 0 -> |changes| = 2 atan(1/2); no turn
    m = empty_map((8.0, 4.0, 4.0))
    w = np.array([[3, 2, 1], [5, 2, 2], [6, 2, 2]], float)
    bd = leg_of(m, [1, 2, 1], [7, 2, 2], 3).breakdown(w)
    assert bd["turn_rad"] == pytest.approx(0.0, abs=1e-12)
    assert bd["climb_change_rad"] == pytest.approx(2 * math.atan(0.5))
    assert bd["F1"] == pytest.approx(2 + math.sqrt(5) + 2)


def test_turn_at_a_fixed_point_is_charged_through_the_neighbouring_chords():
    m = empty_map((6.0, 4.0, 4.0))
    route = RouteProblem(m, [[1, 1, 2], [5, 1, 2], [5, 3, 2]], n_waypoints=3)
    l0, l1 = route.legs
    assert l0.prev_dir is None and np.allclose(l0.next_dir, [0, 1, 0])
    assert np.allclose(l1.prev_dir, [1, 0, 0]) and l1.next_dir is None
    # straight legs: each pays the quarter turn at the middle fixed point once
    assert l0.breakdown(l0.straight_line())["turn_rad"] == pytest.approx(math.pi / 2)
    assert l1.breakdown(l1.straight_line())["turn_rad"] == pytest.approx(math.pi / 2)
    path, idx = route.join([l0.straight_line(), l1.straight_line()])
    assert idx == [0, 4, 8] and np.allclose(path[idx], route.fixed_points)
    whole = route.breakdown(path)
    assert whole["turn_rad"] == pytest.approx(math.pi / 2)  # the joined path turns once
    assert whole["F1"] == pytest.approx(6.0)


def test_path_through_a_wall_is_infeasible_with_a_finite_ranked_penalty():
    # wall: voxel centres 4.65..5.35 occupied (0.8 m). Along x the clearance of the voxel d
    # voxels from the wall is 0.1 d - 0.05. Samples every 0.05 m from x = 1.025, never on a
    # voxel face. F2 / k = 0.8 * 0.5 + 2 * 0.1 * (0.45 + 0.35 + 0.25 + 0.15 + 0.05) = 0.65.
    # With r = 0.2: violation V = 0.8 * 0.2 + 2 * 0.1 * (0.15 + 0.05) = 0.2 (metres x metres).
    # (the wall leaves a 0.6 m gap under the ceiling, so both sides are one connected free space)
    m = Map.from_boxes([{"min": [4.6, 0, 0], "max": [5.4, 4, 3.4]}], [[0, 0, 0], [10.5, 4, 4]], RES)
    a, b = [1.025, 2, 2], [9.025, 2, 2]
    leg = leg_of(m, a, b, 7, safety_distance=0.5, uav_radius=0.2)
    w = on_chord(a, b, 7)
    bd = leg.breakdown(w)
    assert not bd["feasible"] and bd["min_clearance"] == 0.0
    assert bd["F2"] == pytest.approx(10 * 0.65, rel=1e-4)
    assert bd["violation"] == pytest.approx(0.2, rel=1e-4)
    wt = CostWeights()
    expected = 8.0 + 6.5 + wt.infeasible_base + wt.infeasible_scale * 0.2
    assert bd["cost"] == pytest.approx(expected, rel=1e-5)
    assert leg.evaluate(w) == pytest.approx(expected, rel=1e-3)
    # a thicker wall is ranked as more infeasible; every infeasible path costs more than a feasible one
    m2 = Map.from_boxes([{"min": [4.6, 0, 0], "max": [6.2, 4, 3.4]}], [[0, 0, 0], [10.5, 4, 4]], RES)
    thick = leg_of(m2, a, b, 7, safety_distance=0.5, uav_radius=0.2).evaluate(w)
    assert thick > leg.evaluate(w) > wt.infeasible_base


def test_outside_the_map_and_nonfinite_paths_get_finite_costs():
    m = empty_map()
    leg = leg_of(m, [1, 2, 2], [9, 2, 2], 3)
    W = np.stack([on_chord([1, 2, 2], [9, 2, 2], 3)] * 4)
    W[1, 1] = [5, 2, 6.0]  # 2 m above the map
    W[2, 1] = [5, 2, 9.0]  # 5 m above: more infeasible
    W[3, 1] = [np.nan, 2, 2]
    c = leg.evaluate(W)
    assert np.isfinite(c).all()
    assert c[0] < 100 < c[1] < c[2] <= NONFINITE_COST
    assert c[3] == NONFINITE_COST
    T = leg.terms(W, backend="numpy")
    assert T[1, T_NBAD] > 0 and T[1, T_MINC] == 0.0


def test_numba_kernel_matches_numpy_reference():
    m = Map.from_boxes([{"min": [4, 0, 0], "max": [5, 2.5, 4]}, {"min": [7, 1.5, 0], "max": [7.5, 4, 2]}],
                       [[0, 0, 0], [10, 4, 4]], RES)
    route = RouteProblem(m, [[1, 1, 2], [9, 3, 1], [9, 3, 3]], n_waypoints=6)
    rng = np.random.default_rng(5)
    for leg in route.legs:
        W = leg.random_cartesian(300, rng)
        W[:100] = leg.straight_line() + rng.normal(0, 0.3, (100, 6, 3))
        ref = leg.terms(W, backend="numpy")
        leg.skip = False
        exact = leg.terms(W)
        leg.skip = True
        fast = leg.terms(W)
        # uniform sampling: the same samples, so the same numbers up to rounding
        np.testing.assert_allclose(exact, ref, rtol=1e-9, atol=1e-9)
        # skipping: exact where nothing is near, F2/violation integrated on shifted samples
        np.testing.assert_allclose(fast[:, :4], ref[:, :4], rtol=1e-9, atol=0.05 * ref[:, T_F2].max() + 1e-9)
        c_ref, c_fast = leg.cost_from_terms(ref), leg.cost_from_terms(fast)
        feas = ref[:, T_NBAD] == 0
        agree = (fast[:, T_NBAD] == 0) == feas
        assert agree.mean() > 0.97
        both = feas & agree
        np.testing.assert_allclose(c_fast[both], c_ref[both], rtol=0.02)
        assert np.all(fast[:, T_VIOL] >= 0)


def test_spherical_costs_equal_cartesian_costs_and_shapes():
    leg = leg_of(empty_map(), [1, 2, 2], [9, 2, 2], 5)
    rng = np.random.default_rng(0)
    S = leg.random_spherical(50, rng)
    W = leg.to_cartesian(S)
    assert np.array_equal(leg.evaluate_spherical(S), leg.evaluate(W))
    X = W.reshape(50, -1)
    assert np.array_equal(leg.evaluate_flat(X), leg.evaluate(W))
    assert leg.evaluate_flat(X[0]) == leg.evaluate(W)[0]
    assert np.array_equal(leg.scipy_objective(X.T), leg.evaluate(W))
    out = {}
    leg._evaluate(X, out)
    assert out["F"].shape == (50, 1)
    assert leg.xl.shape == leg.xu.shape == (leg.dim,) == (15,)
    with pytest.raises(PlanError, match="shape"):
        leg.evaluate_flat(np.zeros((3, 7)))


def test_clearance_method_is_the_cost_functions_clearance():
    m = Map.from_boxes([{"min": [0, 0, 0], "max": [10, 4, 1.6]}], [[0, 0, 0], [10, 4, 4]], RES)
    leg = leg_of(m, [1, 2, 2], [9, 2, 2], 3)
    pts = np.array([[5, 2, 2.0], [5, 2, 2.4], [5, 2, 9.0]])
    c = leg.clearance(pts)
    assert c[0] == pytest.approx(0.45, abs=1e-6)
    assert c[1] == pytest.approx(m.clearance(pts[1:2])[0], abs=1e-6)  # far from the region border
    assert c[2] == 0.0


def test_cost_weights_are_checked():
    with pytest.raises(PlanError, match="k"):
        CostWeights(k=-1)
    with pytest.raises(PlanError, match="b1"):
        CostWeights(b1=float("nan"))


def test_safe_radius_never_reaches_a_costly_voxel():
    """Brute force on a small grid: within sr(v) of voxel v's cube there is no voxel cube whose
    clearance is below l (the kernel's skipping is exact), and sr is not needlessly small: at
    most two voxels (sqrt(3) + 1/2 res) under the exact gap. (It used to be the exact gap, from
    a distance transform per leg that cost most of a default plan's time.)"""
    from planner.problem import region_field, safe_radius

    m = Map.from_boxes([{"min": [0.9, 0.9, 0.3], "max": [1.1, 1.3, 0.7]}], [[0, 0, 0], [2.0, 1.6, 1.0]], RES)
    field, _ = region_field(m)
    l = 0.35
    sr = safe_radius(field, RES, l)
    costly = np.argwhere(field.astype(np.float64) - 0.5 * RES < l)
    cells = np.argwhere(np.ones(field.shape, bool))
    for v in cells[::7]:
        gap = RES * np.sqrt((np.maximum(np.abs(costly - v) - 1, 0) ** 2).sum(1)).min()
        assert sr[tuple(v)] <= gap + 1e-6
        border = RES * min(min(v[a], field.shape[a] - 1 - v[a]) for a in range(3))
        assert sr[tuple(v)] >= min(gap, border) - (np.sqrt(3) + 0.5) * RES - 1e-6
