"""The scan-like test corridors (mapping.scan_corridors) are what a LiDAR map of a real tunnel
looks like, and the same every time for a seed: the other tests rely on both."""
import subprocess
import sys

import numpy as np
import pytest

from mapping import Map, load_points
from mapping.errors import MapError
from mapping.scan_corridors import CORRIDORS, make_scan_corridor


@pytest.fixture(scope="module", params=sorted(CORRIDORS))
def corridor(request):
    return make_scan_corridor(request.param, seed=3)


def test_same_seed_same_cloud_other_seed_other_noise():
    a, b, c = (make_scan_corridor("bent-round", s) for s in (5, 5, 6))
    np.testing.assert_array_equal(a.points, b.points)
    assert a.points.shape != c.points.shape or not np.array_equal(a.points, c.points)


def test_walls_carry_centimetre_noise():
    """Range noise of 1-2 cm: the round tunnel's wall points scatter about the radius."""
    corridor = make_scan_corridor("bent-round", seed=3)
    walls = corridor.points[:-len(corridor.dust)]
    d = corridor.distance_to_axis(walls)
    on_wall = np.abs(d - 1.5) < 0.08
    assert on_wall.mean() > 0.8
    spread = np.std(d[on_wall] - 1.5)
    assert 0.01 <= spread <= 0.03


def test_dust_floats_in_the_air_away_from_walls(corridor):
    walls = corridor.points[:-len(corridor.dust)]
    assert len(corridor.dust) >= 200
    from scipy.spatial import cKDTree

    gap, _ = cKDTree(walls).query(corridor.dust)
    assert np.median(gap) > 0.3  # isolated points, not a surface


def test_holes_are_smaller_than_the_uav(corridor):
    holes = [h for h in corridor.features["holes"] if not h.get("gap")]
    assert holes, "a scan has occlusion shadows"
    assert max(h["radius_m"] for h in holes) < corridor.uav_radius


def test_ends_are_open(corridor):
    """No end caps: nothing within the section on the axis line beyond either end."""
    if corridor.name == "pillar-hall":
        pytest.skip("the hall's doorways are checked by its walls")
    walls = corridor.points[:-len(corridor.dust)]
    for end, inward in ((corridor.axis[0], corridor.axis[3] - corridor.axis[0]),
                        (corridor.axis[-1], corridor.axis[-4] - corridor.axis[-1])):
        t = inward / np.linalg.norm(inward)
        rel = walls - end
        along = rel @ t
        radial = np.linalg.norm(rel - along[:, None] * t, axis=1)
        assert not np.any((along < -0.05) & (radial < 0.5 * corridor.inner_half_width))


def test_mission_points_have_room_once_dust_is_gone(corridor):
    walls = corridor.points[:-len(corridor.dust)]
    m = Map.from_points(walls, 0.1).restricted_to(corridor.fixed_points)
    assert np.all(m.clearance(corridor.fixed_points) > 0.4)


@pytest.mark.slow  # over 2 s: out of the inner loop (CONTRIBUTING, "Adding a test")
def test_cli_writes_a_ply_the_loader_reads(tmp_path):
    out = tmp_path / "tunnel.ply"
    r = subprocess.run([sys.executable, "-m", "cli.main", "map", "scan", "sloped-horseshoe", str(out),
                        "--seed", "2", "--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    pts = load_points(out)
    np.testing.assert_allclose(pts, make_scan_corridor("sloped-horseshoe", 2).points)
    assert '"dust_points": 300' in r.stdout


def test_unknown_corridor_is_a_clear_error():
    with pytest.raises(MapError, match="unknown scan corridor 'nope'"):
        make_scan_corridor("nope")
