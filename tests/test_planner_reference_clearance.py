"""One clearance (issue 17 item 2): a reference path that keeps a clearance keeps it under its leg's cost.

The reference search and each leg's cost read the same field: the leg's own (its region, with
the region's border counted as an obstacle). Before, a dense map's reference was searched and
measured on the whole map's field, so a path could be "clear" there and leave the leg's region:
on the scan corridor wall-gap-u, leg 1's reference kept 0.516 m on the map and scored F ~26 000,
infeasible, under its leg's cost. Here every leg's reference path, scored as a polyline by its
leg's cost, must be feasible whenever the reference measured at least the UAV radius along it,
and keep what the reference measured (the cost samples inside the voxels the exact check reads).

A leg's region grows until its free space joins the leg's ends (``planner.problem.leg_problems``),
so a leg that has to go around a bend can be flown inside its own box. Maps: the three scenes, a sparse map (bricked leg fields) and the five scan-like corridors as a
user's scan is loaded (``Map.from_scan``: dust filtered, the space outside the scan not free),
at seeds 4 and 9 (not the seeds the corridors were developed on).
"""
import numpy as np
import pytest

from mapping import Map, SparseMap, load_scene
from mapping.scan_corridors import CORRIDORS, make_scan_corridor
from planner import RouteProblem
from planner.reference import ReferenceCache
from tests.test_mapping_sparse import BOUNDS, FIXED, SOLID

#: the plan for flight's required clearance above the UAV radius (flight.profile's tracking margin)
MARGIN = 0.25
FAST = {"scene1", "scene2", "sparse-lbend", "wall-gap-u-4"}


def problem(name: str) -> RouteProblem:
    if name.startswith("scene"):
        sc = load_scene(name)
        return RouteProblem.from_scene(sc, required_clearance=sc.uav_radius + MARGIN)
    if name == "sparse-lbend":
        m = SparseMap.from_dense(Map.from_boxes(SOLID, BOUNDS, 0.1), FIXED)
        return RouteProblem(m, FIXED, safety_distance=0.5, uav_radius=0.25, required_clearance=0.25 + MARGIN)
    corridor, seed = name.rsplit("-", 1)
    c = make_scan_corridor(corridor, int(seed))
    m = Map.from_scan(c.points, 0.1, name=corridor)
    return RouteProblem(m, c.fixed_points, safety_distance=0.5, uav_radius=c.uav_radius,
                        required_clearance=c.uav_radius + MARGIN)


NAMES = (["scene1", "scene2", "scene3", "sparse-lbend"]
         + [f"{c}-{s}" for c in CORRIDORS for s in (4, 9)])


@pytest.mark.parametrize("name", [n if n in FAST else pytest.param(n, marks=pytest.mark.slow) for n in NAMES])
def test_a_reference_that_keeps_its_clearance_is_feasible_under_its_legs_cost(name):
    p = problem(name)
    refs = ReferenceCache(p)
    clear, found = 0, 0
    for c in sorted({p.safety_distance, max(p.safety_distance, p.required_clearance or 0.0)}):
        for leg, ref in zip(p.legs, refs.at(c), strict=True):
            if ref.length is None:
                continue
            found += 1
            bd = leg.polyline_breakdown(ref.path)
            where = f"{name} at {c} m, leg {leg.index} ({ref.note or 'searched'}): reference {ref.min_clearance:.3f} m"
            assert bd["length"] == pytest.approx(ref.length, rel=1e-9), where
            if ref.min_clearance >= leg.uav_radius:
                clear += 1
                assert bd["feasible"], f"{where}, the leg's cost: infeasible, F {bd['cost']:.0f}"
                assert bd["min_clearance"] >= ref.min_clearance - 1e-6, f"{where}, the leg's cost {bd['min_clearance']:.3f} m"
    assert found and clear >= 0.5 * found, f"{name}: {clear} of {found} references keep the UAV radius"


def test_a_legs_region_holds_the_way_between_its_ends():
    """wall-gap-u's leg 1 joins its ends only around the U-bend, 6 m beyond them: its region
    (the box its optimiser searches) grows until it holds that way, so the reference path lies
    in it and the leg's cost finds it feasible (before: F ~30 000 for every path the leg's
    optimiser could try, the joined path made feasible only by the seed replacement)."""
    p = problem("wall-gap-u-4")
    leg, ref = p.legs[1], ReferenceCache(p).at(p.safety_distance)[1]
    assert leg.box[1, 0] > max(leg.a[0], leg.b[0]) + 3.0 + 1.0  # grown beyond the default margin
    assert np.all((ref.path >= leg.box[0]) & (ref.path <= leg.box[1]))
    assert ref.min_clearance >= p.safety_distance and leg.polyline_breakdown(ref.path)["feasible"]
    assert all(lg.box[1, 0] - max(lg.a[0], lg.b[0]) < 3.0 + 0.1 + 1e-6 for lg in p.legs if lg is not leg)  # the others: 3 m (whole voxels)


def test_a_reference_that_leaves_its_legs_region_says_so():
    """With the region fixed by the caller (``search_margin``), the reference still gives the
    map's shortest path (the joined path may follow it) but measures it on the leg's field,
    where it is not clear, and says why."""
    c = make_scan_corridor("wall-gap-u", 4)
    p = RouteProblem(Map.from_scan(c.points, 0.1), c.fixed_points, safety_distance=0.5, uav_radius=c.uav_radius,
                     search_margin=3.0)
    ref = ReferenceCache(p).at(p.safety_distance)[1]
    assert ref.length is not None and ref.min_clearance < p.uav_radius
    assert "leaves the leg's region" in ref.note
    assert not np.all((ref.path >= p.legs[1].box[0]) & (ref.path <= p.legs[1].box[1]))
    assert not p.legs[1].polyline_breakdown(ref.path)["feasible"]
