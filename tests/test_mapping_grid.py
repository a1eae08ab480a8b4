"""Voxelisation, octree agreement, distance field against brute force, map files, limits."""
import numpy as np
import pytest

from mapping import DistanceField, Map, MapError, voxelize
from mapping.octree import octree_leaves


def small_cloud():
    rng = np.random.default_rng(3)
    # a floor patch, a wall and a few scattered points
    floor = np.c_[rng.uniform(0, 4, 800), rng.uniform(0, 2, 800), np.full(800, 0.02)]
    wall = np.c_[rng.uniform(0, 4, 400), np.full(400, 1.98), rng.uniform(0, 1.5, 400)]
    return np.vstack([floor, wall, [[2.0, 1.0, 1.0]]])


def test_voxelize_marks_exactly_the_voxels_that_hold_points():
    pts = small_cloud()
    g = voxelize(pts, 0.1)
    idx = np.floor((pts - g.origin) / g.resolution).astype(int)
    expected = np.zeros(g.shape, bool)
    expected[tuple(idx.T)] = True
    assert np.array_equal(g.occupied, expected)
    # origin snapped to the resolution, bounds hold every point
    np.testing.assert_allclose(g.origin / 0.1, np.round(g.origin / 0.1), atol=1e-9)
    assert np.all(pts >= g.bounds[0]) and np.all(pts < g.bounds[1])
    assert g.is_occupied(np.array([[2.0, 1.0, 1.0]]))[0]
    assert not g.is_occupied(np.array([[2.0, 1.0, 0.6]]))[0]


@pytest.mark.slow
def test_octree_leaves_are_exactly_the_occupied_voxels():
    m = Map.from_points(small_cloud(), 0.1)
    corners = octree_leaves(m.octree)
    leaf_idx = np.round((corners - m.grid.origin) / m.resolution).astype(int)
    as_set = {tuple(i) for i in leaf_idx}
    occ_set = {tuple(i) for i in m.grid.occupied_indices()}
    assert len(corners) == len(as_set)  # no duplicate leaves
    assert as_set == occ_set
    st = m.octree_stats()
    assert st.leaf_nodes == m.grid.occupied_count
    assert 2 ** st.depth >= max(m.grid.shape)


def test_distance_field_matches_brute_force():
    m = Map.from_points(small_cloud(), 0.1)
    occ_c = m.grid.occupied_centres()
    rng = np.random.default_rng(0)
    all_idx = np.argwhere(np.ones(m.grid.shape, bool))
    sample = all_idx[rng.choice(len(all_idx), 300, replace=False)]
    centres = m.grid.index_to_world(sample)
    brute = np.sqrt(((centres[:, None, :] - occ_c[None]) ** 2).sum(-1)).min(1)
    field = m.distance.centre_distance[tuple(sample.T)]
    np.testing.assert_allclose(field, brute, atol=1e-5)
    # clearance: nearest lookup = centre distance minus half a voxel, clipped at 0
    np.testing.assert_allclose(m.clearance(centres), np.maximum(brute - 0.05, 0), atol=1e-5)
    # trilinear agrees with brute force at the centres too
    np.testing.assert_allclose(m.clearance(centres, "linear"), np.maximum(brute - 0.05, 0), atol=1e-4)


def test_clearance_outside_the_map_is_zero_and_shapes_are_kept():
    m = Map.from_points(small_cloud(), 0.1)
    far = np.array([[[-10.0, 0, 0], [2.0, 1.0, 0.8]]])
    c = m.clearance(far)
    assert c.shape == (1, 2)
    assert c[0, 0] == 0.0 and c[0, 1] > 0.1
    with pytest.raises(ValueError):
        m.clearance(far, "cubic")


def test_from_boxes_occupies_voxels_whose_centres_are_inside():
    m = Map.from_boxes([{"min": [1.0, 0, 0], "max": [1.3, 1.0, 1.0]}], [[0, 0, 0], [3, 1, 1]], 0.1)
    assert m.grid.shape == (30, 10, 10)
    assert m.grid.occupied_count == 3 * 10 * 10
    p = np.array([[2.0, 0.5, 0.5]])  # 0.7 m from the box face at x = 1.3
    assert m.clearance(p, "linear")[0] == pytest.approx(0.7, abs=1e-6)
    # nearest: the value at the centre of the voxel holding p (x = 2.05): within half a voxel
    assert m.clearance(p)[0] == pytest.approx(0.75, abs=1e-6)
    with pytest.raises(MapError, match=r"boxes\[0\]"):
        Map.from_boxes([{"min": [1, 1, 1], "max": [0, 2, 2]}], [[0, 0, 0], [3, 3, 3]])
    with pytest.raises(MapError, match="bounds"):
        Map.from_boxes([], [[0, 0, 0], [0, 3, 3]])


def test_map_file_round_trip(tmp_path):
    m = Map.from_points(small_cloud(), 0.1, name="lab", georef=(47.1, 8.5, 400.0))
    f = m.save(tmp_path / "lab.npz", with_distance=True)
    back = Map.load(f)
    assert back.name == "lab" and back.georef == (47.1, 8.5, 400.0)
    assert np.array_equal(back.grid.occupied, m.grid.occupied)
    np.testing.assert_array_equal(back.grid.origin, m.grid.origin)
    np.testing.assert_array_equal(back.distance.centre_distance, m.distance.centre_distance)
    plain = Map.load(m.save(tmp_path / "plain.npz"))  # without the distance field: the georef stays
    assert plain.georef == (47.1, 8.5, 400.0)
    np.testing.assert_allclose(plain.distance.centre_distance, m.distance.centre_distance)
    unreferenced = Map.load(Map.from_points(small_cloud(), 0.1).save(tmp_path / "local.npz"))
    assert unreferenced.georef is None  # a map without a georef does not gain one (NaNs on disk)
    (tmp_path / "junk.npz").write_bytes(b"nope")
    with pytest.raises(MapError, match="cannot read map file"):
        Map.load(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", a=np.arange(3))
    with pytest.raises(MapError, match="not a corridor map"):
        Map.load(tmp_path / "other.npz")


def test_octree_file_opens_in_open3d(tmp_path):
    import open3d as o3d

    m = Map.from_points(small_cloud()[:200], 0.2)
    f = m.save_octree(tmp_path / "m.json")
    tree = o3d.io.read_octree(str(f))
    assert len(octree_leaves(tree)) == m.grid.occupied_count


@pytest.mark.parametrize("res", [0.0, -0.1, float("nan"), float("inf")])
def test_bad_resolution(res):
    with pytest.raises(MapError, match="resolution"):
        voxelize(small_cloud(), res)


def test_voxel_limit_is_enforced_with_the_figures():
    pts = np.array([[0, 0, 0], [1000.0, 1000.0, 10.0]])
    with pytest.raises(MapError, match=r"over the limit of 50,000,000"):
        voxelize(pts, 0.1)
    with pytest.raises(MapError, match="over the limit of 1,000"):
        voxelize(small_cloud(), 0.1, max_cells=1000)


def test_empty_grid_distance_field_is_large_not_nan():
    g = voxelize(np.array([[0.0, 0, 0]]), 0.5, bounds=np.array([[1.0, 1, 1], [2, 2, 2]]))
    assert g.occupied_count == 0
    d = DistanceField(g)
    assert np.isfinite(d.centre_distance).all() and d.centre_distance.min() > 100


def test_restricting_to_reachable_space_closes_the_void_behind_walls(tmp_path):
    # two parallel corridors separated by a 0.3 m-thick solid wall, scanned as surfaces only
    bounds = [[0, 0, 0], [6, 5, 2]]
    walls = [{"min": [0, 2.0, 0], "max": [6, 2.1, 2]}, {"min": [0, 2.9, 0], "max": [6, 3.0, 2]}]
    m = Map.from_boxes(walls, bounds, 0.1)
    behind = np.array([[3.0, 2.5, 1.0]])  # the "free" void inside the wall
    assert m.clearance(behind)[0] > 0.3
    r = m.restricted_to(np.array([[1.0, 1.0, 1.0], [1.0, 4.0, 1.0]]))
    assert r.clearance(behind)[0] == 0.0
    inside = np.array([[3.0, 1.0, 1.0]])
    np.testing.assert_allclose(r.clearance(inside), m.clearance(inside))
    assert r.grid is m.grid and r.reachable.sum() < (~m.grid.occupied).sum()
    back = Map.load(r.save(tmp_path / "restricted.npz"))
    assert np.array_equal(back.reachable, r.reachable)
    assert back.clearance(behind)[0] == 0.0
    with pytest.raises(MapError, match="occupied"):
        m.restricted_to(np.array([[3.0, 2.05, 1.0]]))
    with pytest.raises(MapError, match="outside the map"):
        m.restricted_to(np.array([[30.0, 1.0, 1.0]]))
