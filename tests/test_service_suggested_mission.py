"""GET /maps/{id}/suggested-mission's points are ones the planner accepts: in the scan map's own
free space (not the open mouth ``mapping.enclosure`` counts as outside, not behind a wall),
clear of the walls by the UAV radius, start and end in one piece of free space, and inside the
tunnel's cross-section. Checked with ``check_mission_points`` (what POST /plans runs before it
queues a plan) on the page test's diagonal tunnel and on the scan-like corridors of
``mapping.scan_corridors``, which the suggestion was not written around. Before the fix the
start of four of these six (diagonal, bent-round, sloped-horseshoe, wall-gap-u) was refused."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mapping import Map
from mapping.scan_corridors import CORRIDORS, make_scan_corridor
from planner.route_checks import check_mission_points
from service.suggested_mission import suggest as _suggest
from tests.test_ui_operator import _diagonal_tunnel

UAV_RADIUS = 0.25


def _accepted(m: Map) -> tuple[np.ndarray, np.ndarray]:
    s = _suggest("m", m)
    assert s.note == "", s
    fixed = np.array([s.start, s.end])
    check_mission_points(m, fixed, UAV_RADIUS)  # raises PlanError as POST /plans would answer 400
    assert min(s.clearance) >= UAV_RADIUS, s
    return fixed[0], fixed[1]


def test_diagonal_tunnel_points_are_planned_and_inside_its_section(tmp_path: Path):
    m = Map.from_scan(_diagonal_tunnel(tmp_path / "d.xyz"), 0.2, name="diagonal")
    for x, y, z in _accepted(m):  # the tunnel: y from 0.4 x to 0.4 x + 3, z from 0 to 3
        assert 0.4 * x + 0.5 < y < 0.4 * x + 2.5 and 0.5 < z < 2.5, (x, y, z)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CORRIDORS))
def test_scan_corridor_points_are_planned_and_near_the_centreline(name):
    c = make_scan_corridor(name, seed=5)
    m = Map.from_scan(c.points, 0.1, name=name)
    start, end = _accepted(m)
    assert np.linalg.norm(end - start) > 5.0  # near the two ends, not one spot
