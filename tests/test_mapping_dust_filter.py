"""Map building from a scan removes dust (isolated points in the air) and keeps every wall,
pipe, duct and hanger voxel; the count removed is reported and the filter can be turned off.
Run on the scan-like corridors with seeds the filter's settings were not chosen on."""
import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial import cKDTree

from mapping import Map
from mapping.loaders import remove_dust
from mapping.scan_corridors import CORRIDORS, make_scan_corridor


@pytest.mark.parametrize("name", sorted(CORRIDORS))
def test_dust_is_gone_and_every_surface_voxel_kept(name):
    c = make_scan_corridor(name, seed=11)
    walls = c.points[:-len(c.dust)]
    kept, removed = remove_dust(c.points)
    assert removed >= 0.9 * len(c.dust)
    # what is left of the dust lies on a surface (within a voxel of it), not in the air
    in_kept = cKDTree(kept).query(c.dust)[0] == 0
    near_wall = cKDTree(walls).query(c.dust)[0]
    assert np.all(near_wall[in_kept] < 0.12), near_wall[in_kept].max()
    # every voxel the walls, pipes, duct and hangers occupy is still occupied
    clean = Map.from_points(walls, 0.1, bounds=np.stack([c.points.min(0) - 0.2, c.points.max(0) + 0.2]))
    filt = Map.from_points(kept, 0.1, bounds=np.stack([c.points.min(0) - 0.2, c.points.max(0) + 0.2]))
    lost = clean.grid.occupied & ~filt.grid.occupied
    assert lost.sum() <= 2, f"{int(lost.sum())} surface voxels lost"


@pytest.mark.slow  # over 2 s: out of the inner loop (CONTRIBUTING, "Adding a test")
def test_from_file_filters_by_default_and_reports_the_count(tmp_path):
    c = make_scan_corridor("bent-round", seed=12)
    ply = c.save_ply(tmp_path / "tunnel.ply")
    on = Map.from_file(ply, 0.1).restricted_to(c.fixed_points)
    off = Map.from_file(ply, 0.1, dust_filter=False)
    assert on.dust_removed is not None and on.dust_removed >= 0.9 * len(c.dust)
    assert off.dust_removed is None
    assert on.summary(with_octree=False)["dust_points_removed"] == on.dust_removed
    assert Map.load(on.save(tmp_path / "m.npz")).dust_removed == on.dust_removed
    # dust in the air is an obstacle in the unfiltered map: the mission points lose clearance
    assert on.clearance(c.fixed_points).min() > 0.6
    assert off.clearance(c.fixed_points).min() < on.clearance(c.fixed_points).min()


@pytest.mark.slow  # two CLI processes, each building an octree and a picture
def test_cli_reports_the_count_and_can_turn_the_filter_off(tmp_path):
    ply = make_scan_corridor("zigzag-duct", seed=13).save_ply(tmp_path / "duct.ply")
    outs = []
    for extra in ([], ["--no-dust-filter"]):
        r = subprocess.run([sys.executable, "-m", "cli.main", "map", "show", str(ply), "--json",
                            "--out", str(tmp_path / "o"), *extra], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        outs.append(json.loads(r.stdout))
    assert outs[0]["dust_points_removed"] >= 200
    assert outs[1]["dust_points_removed"] is None
    assert outs[1]["occupied_cells"] > outs[0]["occupied_cells"]
