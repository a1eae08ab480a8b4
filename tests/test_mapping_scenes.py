"""The three benchmark corridors build through the point-cloud loader and their mission points
lie in free space with the scene's safety clearance."""
import numpy as np
import pytest
import yaml

from mapping import MapError, load_scene
from mapping.scenes import obstacle_boxes, sample_scene_cloud, scene_names


def test_three_scenes_ship():
    # the three benchmark corridors, and the two 1 km corridors of benchmarks/bench_corridor_scale.py
    assert scene_names() == ["corridor1km", "corridor1km_straight", "scene1", "scene2", "scene3"]


@pytest.mark.parametrize("name", ["scene1", "scene2", "scene3"])
def test_inspection_points_are_in_free_space_with_safety_clearance(name):
    sc = load_scene(name)
    pts = sc.fixed_points
    assert sc.map.contains(pts).all()
    assert not sc.map.grid.is_occupied(pts).any()
    clear = sc.map.clearance(pts, "linear")
    assert (clear >= sc.safety_distance).all(), dict(zip(range(len(pts)), clear.round(3), strict=True))
    # corridors as the paper describes: 60-150 m long, a few metres wide and high
    ext = sc.map.bounds[1] - sc.map.bounds[0]
    assert 60 <= ext.max() <= 151


@pytest.mark.parametrize("name", ["scene1", "scene3"])
def test_stairs_and_fittings_are_obstacles(name):
    sc = load_scene(name)
    spec = yaml.safe_load(sc.path.read_text())
    for lo, hi in obstacle_boxes(spec):
        centre = (lo + hi) / 2
        surface = np.array([[centre[0], centre[1], hi[2]]])  # top face of each solid box/step
        near = sc.map.clearance(surface + [0, 0, 0.01], "nearest")
        assert near[0] <= 0.06, (lo, hi, near)


def test_scene1_has_a_descent_and_scene3_a_junction():
    s1 = load_scene("scene1")
    assert s1.fixed_points[:, 2].max() - s1.fixed_points[:, 2].min() > 2.5
    s3 = load_scene("scene3")
    travel = np.diff(s3.fixed_points, axis=0)
    assert (np.abs(travel[:, 0]) > 5).any() and (np.abs(travel[:, 1]) > 5).any()


def test_generated_cloud_is_deterministic_and_noisy():
    sc = load_scene("scene2")
    spec = yaml.safe_load(sc.path.read_text())
    a = sample_scene_cloud(spec)
    b = sample_scene_cloud(spec)
    np.testing.assert_array_equal(a, b)
    floor = a[np.abs(a[:, 2]) < 0.1, 2]
    assert 0.005 < floor.std() < 0.03  # ~1 cm range noise on the floor


def test_unknown_scene_is_a_clear_error():
    with pytest.raises(MapError, match="not a scene"):
        load_scene("scene99")


def test_scene3_rock_between_corridors_is_not_free():
    sc = load_scene("scene3")
    rock = np.array([[30.0, 10.0, 1.5]])  # between the main corridor and the branch
    assert sc.map.clearance(rock)[0] == 0.0
