"""The grid reference path (planner.reference) against shortest lengths computed by hand."""
import numpy as np
import pytest

from mapping import Map
from planner.errors import PlanError
from planner.reference import route_reference_lengths, route_reference_paths


def corridor_map(length=10.0, res=0.1):
    """A 3 m x 3 m square tunnel along x: floor, ceiling and side walls 0.2 m thick."""
    b = np.array([[0, 0, 0], [length, 3.0, 3.0]])
    walls = [{"min": [0, 0, 0], "max": [length, 3.0, 0.2]}, {"min": [0, 0, 2.8], "max": [length, 3.0, 3.0]},
             {"min": [0, 0, 0], "max": [length, 0.2, 3.0]}, {"min": [0, 2.8, 0], "max": [length, 3.0, 3.0]}]
    return Map.from_boxes(walls, b, res)


def wall_map(gap_from=3.0, res=0.1):
    """A 0.2 m wall across a 10 x 6 x 2 m box at x = 4.9..5.1, solid for y < gap_from."""
    return Map.from_boxes([{"min": [4.9, 0, 0], "max": [5.1, gap_from, 2.0]}],
                          np.array([[0, 0, 0], [10.0, 6.0, 2.0]]), res)


def around_corners(a, b, c1, c2, d):
    """Shortest planar path a -> b around the eroded top edge of the wall (corners c1, c2, radius d):
    tangent, arc, straight over the wall, arc, tangent (a and b symmetric about the wall)."""
    u = a - c1
    dist = np.linalg.norm(u)
    tangent = np.sqrt(dist ** 2 - d ** 2)
    beta = np.arccos(d / dist)
    ang_u = np.arctan2(u[1], u[0]) % (2 * np.pi)
    arc = (ang_u - beta) - np.pi / 2
    return 2 * (tangent + d * arc) + np.linalg.norm(c2 - c1)


def test_straight_corridor_is_the_straight_line():
    m = corridor_map()
    fixed = np.array([[1.0, 1.5, 1.5], [6.0, 1.5, 1.5], [9.0, 1.2, 1.8]])
    refs = route_reference_paths(m, fixed, safety_distance=0.5, uav_radius=0.25)
    exact = np.linalg.norm(np.diff(fixed, axis=0), axis=1)
    assert [r.length for r in refs] == pytest.approx(exact, abs=1e-9)
    for r in refs:
        assert r.clearance_used == 0.5 and r.min_clearance >= 0.5
        assert r.grid_length >= r.length  # the raw 26-connected path is longer: smoothing matters
    # endpoints are the fixed points
    assert np.allclose(refs[0].path[0], fixed[0]) and np.allclose(refs[-1].path[-1], fixed[-1])


@pytest.mark.parametrize("coarsen", [1, 2])
def test_wall_with_gap_matches_hand_computed_length(coarsen):
    # the leg's region (the box its optimiser searches, the field its cost and its reference
    # read) is its ends' box grown by 3 m: y <= 4, so the way over the wall's top edge (y = 2.5)
    # at d = 0.5 fits inside it (at y = 3, as before the region counted, it would not)
    top = 2.5
    m = wall_map(gap_from=top)
    d = 0.5
    a, b = np.array([2.0, 1.0, 1.0]), np.array([8.0, 1.0, 1.0])
    exact = around_corners(a[:2], b[:2], np.array([4.9, top]), np.array([5.1, top]), d)
    (ref,) = route_reference_paths(m, np.stack([a, b]), safety_distance=d, uav_radius=0.25, coarsen=coarsen)
    assert ref.clearance_used == d and ref.min_clearance >= d
    # within the voxel discretisation (clearance is quantised to 0.1 m voxels) and the chord
    # approximation of the arcs; far below the ~8 % a raw 26-connected path would add
    assert exact - 0.02 <= ref.length <= exact * 1.015
    assert ref.grid_length > ref.length
    # the path really goes over the wall's top edge with the safety distance
    assert ref.path[:, 1].max() >= top + d - 0.1


def test_narrow_gap_falls_back_to_uav_radius_and_disconnected_gives_none():
    # the opening between the wall and the far side (a solid strip y > 5.8) is 0.8 m: closed at
    # l = 0.5 (needs 1.0 m), open at r = 0.25
    m = Map.from_boxes([{"min": [4.9, 0, 0], "max": [5.1, 5.0, 2.0]}, {"min": [0, 5.8, 0], "max": [10, 6, 2]}],
                       np.array([[0, 0, 0], [10.0, 6.0, 2.0]]), 0.1)
    fixed = np.array([[2.0, 1.0, 1.0], [8.0, 1.0, 1.0]])
    (ref,) = route_reference_paths(m, fixed, safety_distance=0.5, uav_radius=0.25)
    assert ref.clearance_used == 0.25 and "UAV radius" in ref.note
    assert ref.length > np.linalg.norm(fixed[1] - fixed[0]) + 2.0
    # a full wall: no path at all
    m2 = Map.from_boxes([{"min": [4.9, 0, 0], "max": [5.1, 6.0, 2.0]}], np.array([[0, 0, 0], [10.0, 6.0, 2.0]]), 0.1)
    assert route_reference_lengths(m2, fixed, 0.5, 0.25) == [None]


def test_bad_input_raises_plan_error():
    m = corridor_map()
    with pytest.raises(PlanError, match="outside the map"):
        route_reference_paths(m, np.array([[1.0, 1.5, 1.5], [20.0, 1.5, 1.5]]), 0.5, 0.25)
    with pytest.raises(PlanError, match="fixed_points"):
        route_reference_paths(m, np.array([1.0, 1.5, 1.5]), 0.5, 0.25)
    with pytest.raises(PlanError, match="uav_radius"):
        route_reference_paths(m, np.array([[1.0, 1.5, 1.5], [2.0, 1.5, 1.5]]), 0.2, 0.25)
