"""Sparse maps (corridor scale): the same reachable space, distances and plans as a dense map."""
import numpy as np
import pytest
from _corridors import L_BEND_BOUNDS as BOUNDS
from _corridors import L_BEND_SOLID as SOLID

import mapping.sparse_map as sm
from mapping import Map, MapError, SparseMap
from mapping.interface import LegField
from planner import PlanError, RouteProblem, plan_route
from planner.problem import LegProblem, Scoring, region_field
from planner.weights import CostWeights

# points in the L-bend corridor (tests/_corridors.py), whose map here is built as a scan sees it
FIXED = np.array([[3.0, 2.5, 2.0], [20.0, 2.5, 2.0], [27.5, 15.0, 2.0]])
BEHIND_THE_WALL = np.array([[6.0, 13.0, 2.0]])


@pytest.fixture(scope="module")
def dense():
    return Map.from_boxes(SOLID, BOUNDS, 0.1)


def dense_of_bricks(table, blocks, shape):
    out = np.zeros(tuple(np.asarray(table.shape) * sm.BRICK), np.float32)
    for idx in np.argwhere(table >= 0):
        out[tuple(slice(i * sm.BRICK, (i + 1) * sm.BRICK) for i in idx)] = blocks[table[tuple(idx)]]
    return out[:shape[0], :shape[1], :shape[2]]


@pytest.mark.parametrize("tile,chunk", [pytest.param(256, 128, marks=pytest.mark.slow), (32, 64)])
def test_reachable_space_and_distances_equal_the_dense_maps(dense, monkeypatch, tile, chunk):
    """Across labelling tiles and distance chunks (small ones force both to be cut): the same
    reachable voxels as ``Map.restricted_to`` and the same distance field, capped."""
    monkeypatch.setattr(sm, "TILE", tile)
    monkeypatch.setattr(sm, "CHUNK", chunk)
    restricted = dense.restricted_to(FIXED)
    s = SparseMap.from_dense(dense, FIXED)
    assert s.reachable_count == int(restricted.reachable.sum())
    idx = np.argwhere(restricted.reachable)
    assert s._comp_at(idx).min() == 1
    shape = np.asarray(dense.grid.shape)
    for cap in (10.0, 0.7):  # 10 m: exact everywhere; 0.7 m: exact below the cap, cap above it
        table, blocks = s.region_bricks(np.zeros(3, np.int64), shape, cap=cap, border=False)
        got = dense_of_bricks(table, blocks, shape)
        # edt's float32 arithmetic vs scipy's float64: equal to float32 rounding
        np.testing.assert_allclose(got, np.minimum(restricted.distance.centre_distance, np.float32(cap)), rtol=0, atol=2e-6)
    # a region: the dense planner's region field (border folded in) over the same voxels
    lo, hi = np.array([8.0, 0.8, 0.0]), np.array([29.0, 12.0, 4.0])
    fld, org = region_field(restricted, lo, hi)
    i0 = np.floor((lo - dense.grid.origin) / 0.1 + 1e-9).astype(int)
    i1 = np.ceil((hi - dense.grid.origin) / 0.1 - 1e-9).astype(int)
    table, blocks = s.region_bricks(i0, i1, cap=10.0)
    np.testing.assert_allclose(dense_of_bricks(table, blocks, i1 - i0), fld, rtol=0, atol=2e-6)


def test_point_clearance_equals_the_dense_maps_below_the_cap(dense):
    restricted = dense.restricted_to(FIXED)
    s = SparseMap.from_dense(dense, FIXED)
    pts = np.random.default_rng(0).uniform([1.0, 1.0, 0.5], [29.0, 19.0, 3.5], (200, 3))
    np.testing.assert_allclose(s.clearance(pts), np.minimum(restricted.clearance(pts), s.cap - 0.05), atol=1e-6)
    assert s.clearance(np.array([[-1.0, 2.0, 2.0]]))[0] == 0.0  # outside the map


def test_bricked_leg_scores_exactly_like_the_dense_leg(dense):
    """The cost kernel's brick lookup: the same field as bricks gives the same terms, with and
    without skipping, and the numpy reference agrees."""
    restricted = dense.restricted_to(FIXED)
    fld, org = region_field(restricted, np.array([1.0, 0.5, 0.0]), np.array([29.0, 19.0, 4.0]))
    pad = [(0, (-n) % 8) for n in fld.shape]
    padded = np.pad(fld, pad)
    X, Y, Z = (n // 8 for n in padded.shape)
    bl = padded.reshape(X, 8, Y, 8, Z, 8).transpose(0, 2, 4, 1, 3, 5).reshape(-1, 8, 8, 8)
    keep = np.flatnonzero(bl.reshape(len(bl), -1).max(axis=1) > 0)
    table = np.full((X, Y, Z), -1, np.int32)
    table[np.unravel_index(keep, (X, Y, Z))] = np.arange(len(keep))
    rng = np.random.default_rng(1)
    a, b = FIXED[1], FIXED[2]
    W = a + rng.uniform(0, 1, (64, 10, 1)) * (b - a) + rng.normal(0, 0.8, (64, 10, 3))
    for skip in (True, False):
        scoring = Scoring(CostWeights(), safety_distance=0.5, uav_radius=0.25, skip=skip)
        d = LegProblem(a, b, 10, LegField(org, dense=fld), 0.1, scoring, prev_dir=FIXED[1] - FIXED[0])
        s = LegProblem(a, b, 10, LegField(org, bricks=(table, bl[keep], fld.shape)), 0.1, scoring,
                       prev_dir=FIXED[1] - FIXED[0])
        np.testing.assert_array_equal(s.terms(W), d.terms(W))
    np.testing.assert_allclose(s.terms(W, backend="numpy"), d.terms(W, backend="numpy"))
    np.testing.assert_array_equal(s.clearance(W), d.clearance(W))


def test_a_sparse_l_bend_plans_feasibly_and_like_the_dense_map(dense):
    s = SparseMap.from_dense(dense, FIXED)
    rs = plan_route(RouteProblem(s, FIXED, safety_distance=0.5, uav_radius=0.25), "gspsode", 30, 30, seed=0,
                    lower_bound=False, stall="auto")
    rd = plan_route(RouteProblem(dense.restricted_to(FIXED), FIXED, safety_distance=0.5, uav_radius=0.25),
                    "gspsode", 30, 30, seed=0, lower_bound=False, stall="auto")
    assert rs.feasible and all(leg["feasible"] for leg in rs.legs)
    assert rs.cost == pytest.approx(rd.cost, rel=0.01)
    assert rs.breakdown["min_clearance"] >= 0.5  # the bend is taken at the safety distance


def test_points_in_separate_free_spaces_are_refused(dense):
    pts = np.vstack([FIXED, BEHIND_THE_WALL])
    s = SparseMap.from_dense(dense, pts)
    comp = s.components(pts)
    assert comp[0] == comp[1] == comp[2] != comp[3] > 0
    with pytest.raises(PlanError, match="not connected"):
        RouteProblem(s, pts, safety_distance=0.5, uav_radius=0.25)
    only = SparseMap.from_dense(dense, FIXED)  # built from the corridor: behind the wall is not free
    assert only.components(BEHIND_THE_WALL)[0] == 0
    with pytest.raises(PlanError, match="not in the map's free space"):
        RouteProblem(only, pts, safety_distance=0.5, uav_radius=0.25)


def test_sparse_map_file_round_trip(dense, tmp_path):
    s = SparseMap.from_dense(dense, FIXED)
    path = s.save(tmp_path / "l.npz", with_distance=True)
    back = Map.load(path)
    assert isinstance(back, SparseMap)
    assert np.array_equal(back.brick_keys, s.brick_keys) and np.array_equal(back.brick_comp, s.brick_comp)
    assert np.array_equal(back.grid.occupied_ids, s.grid.occupied_ids)
    assert back.grid.is_occupied(np.array([[5.0, 0.8, 2.0], [5.0, 2.5, 2.0]])).tolist() == [True, False]


def test_from_points_and_a_leaking_scan_is_refused():
    # a closed 6 x 3 x 3 m box shell sampled as a scan (every 4 cm, edges overlapping)
    size = np.array([6.0, 3.0, 3.0])
    faces = []
    for ax in range(3):
        u, v = [k for k in range(3) if k != ax]
        gu, gv = np.meshgrid(np.arange(-0.1, size[u] + 0.1, 0.04), np.arange(-0.1, size[v] + 0.1, 0.04), indexing="ij")
        for val in (0.0, size[ax]):
            p = np.zeros((gu.size, 3))
            p[:, u], p[:, v], p[:, ax] = gu.ravel(), gv.ravel(), val
            faces.append(p)
    cloud = np.vstack(faces)
    bounds = np.array([[-1.0, -1.0, -1.0], [7.0, 4.0, 4.0]])
    s = SparseMap.from_points(cloud, 0.1, seeds=np.array([[3.0, 1.5, 1.5]]), bounds=bounds)
    assert 0.8 * 60 * 30 * 30 < s.reachable_count <= 60 * 30 * 30  # the box's inside, not the space around it
    assert s.clearance(np.array([[3.0, 1.5, 1.5]]))[0] == pytest.approx(1.45, abs=0.06)
    dense = Map.from_points(cloud, 0.1, bounds=bounds).restricted_to(np.array([[3.0, 1.5, 1.5]]))
    assert s.reachable_count == int(dense.reachable.sum())
    leaky = cloud[~((cloud[:, 0] == 0.0) & (cloud[:, 1] > 1.0) & (cloud[:, 1] < 2.0) & (cloud[:, 2] > 1) & (cloud[:, 2] < 2))]
    with pytest.raises(MapError, match="hole"):
        SparseMap.from_points(leaky, 0.1, seeds=np.array([[3.0, 1.5, 1.5]]), bounds=bounds, max_cells=60 * 30 * 30)


@pytest.mark.slow
def test_scene1_built_sparsely_plans_like_the_dense_scene(monkeypatch, tmp_path):
    """The scene path: a scene whose box is over the dense limit is built sparsely; scene 1
    forced that way plans feasibly at the default budget, at the dense plan's cost."""
    import mapping.scenes as scenes
    from mapping import load_scene

    dense_sc = load_scene("scene1")
    monkeypatch.setattr(scenes, "DEFAULT_MAX_CELLS", 1000)
    monkeypatch.setenv("CORRIDOR_CACHE_DIR", str(tmp_path))
    sc = load_scene("scene1", use_cache=False)
    assert isinstance(sc.map, SparseMap)
    rs = plan_route(RouteProblem.from_scene(sc), "gspsode", 100, 100, seed=0, lower_bound=False, stall="auto")
    rd = plan_route(RouteProblem.from_scene(dense_sc), "gspsode", 100, 100, seed=0, lower_bound=False, stall="auto")
    assert rs.feasible
    assert rs.cost == pytest.approx(rd.cost, rel=0.02)


def test_a_sparse_map_draws_like_the_dense_map(dense):
    """The plan picture's shading: occupied voxels per column, the same as the dense grid's."""
    s = SparseMap.from_dense(dense, FIXED)
    np.testing.assert_array_equal(s.grid.projection(2), dense.grid.occupied.sum(axis=2))
    np.testing.assert_array_equal(s.grid.projection(1), dense.grid.occupied.sum(axis=1))
    coarse = s.grid.projection(2, max_pixels=100)  # binned 3 x 3 columns
    assert coarse.shape == (100, 67) and coarse.sum() == dense.grid.occupied_count


def test_a_bricked_leg_survives_pickling(dense):
    """The service runs legs in worker processes: a sparse map's leg pickles with its bricks."""
    import pickle

    problem = RouteProblem(SparseMap.from_dense(dense, FIXED), FIXED, safety_distance=0.5, uav_radius=0.25)
    leg = problem.legs[1]
    W = leg.straight_line()[None] + np.random.default_rng(3).normal(0, 0.3, (8, leg.n_waypoints, 3))
    back = pickle.loads(pickle.dumps(leg))
    assert back.bricked
    np.testing.assert_array_equal(back.terms(W), leg.terms(W))


def test_corridor_map_show_reads_a_sparse_map_file(dense, tmp_path, capsys):
    from cli.main import main

    path = SparseMap.from_dense(dense, FIXED).save(tmp_path / "l.npz")
    assert main(["map", "show", str(path), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "(sparse)" in out and f"{int(dense.restricted_to(FIXED).reachable.sum()):,} cells" in out
    assert (tmp_path / "out" / f"{dense.name}.png").stat().st_size > 0
