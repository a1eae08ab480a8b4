"""Every point-cloud format a user's LiDAR tool writes loads to the same points, and bad input
gives an error that says what is wrong."""
import numpy as np
import pytest

from mapping import MapError, load_points
from mapping.loaders import save_points


@pytest.fixture
def cloud():
    rng = np.random.default_rng(7)
    return rng.uniform([0, 0, 0], [5, 3, 2], size=(500, 3))


@pytest.mark.parametrize("suffix", [".ply", ".pcd", ".xyz", ".pts", ".npy"])
def test_each_format_round_trips(tmp_path, cloud, suffix):
    path = save_points(tmp_path / f"cloud{suffix}", cloud)
    pts = load_points(path)
    assert pts.shape == cloud.shape
    # ASCII writers round to ~1e-6 m; binary PLY stores float64
    np.testing.assert_allclose(pts, cloud, atol=1e-5)


def test_text_xyz_written_by_hand_with_header_and_extra_columns(tmp_path):
    f = tmp_path / "scan.pts"
    f.write_text("3\n0 0 0 10 20 30\n1.5,2.5,3.5\n# comment\n4 5 6\n")
    np.testing.assert_allclose(load_points(f), [[0, 0, 0], [1.5, 2.5, 3.5], [4, 5, 6]])


def test_format_override_for_unnamed_upload(tmp_path, cloud):
    f = save_points(tmp_path / "c.pcd", cloud)
    renamed = f.rename(tmp_path / "upload.bin")
    assert load_points(renamed, "pcd").shape == cloud.shape


def test_empty_cloud_is_rejected(tmp_path):
    f = tmp_path / "empty.xyz"
    f.write_text("# nothing\n")
    with pytest.raises(MapError, match="empty"):
        load_points(f)
    np.save(tmp_path / "empty.npy", np.zeros((0, 3)))
    with pytest.raises(MapError, match="empty"):
        load_points(tmp_path / "empty.npy")


def test_nan_and_inf_are_rejected_with_the_row(tmp_path, cloud):
    bad = cloud.copy()
    bad[17, 1] = np.nan
    bad[40, 2] = np.inf
    np.save(tmp_path / "bad.npy", bad)
    with pytest.raises(MapError, match=r"2 point\(s\).*row 17"):
        load_points(tmp_path / "bad.npy")


def test_wrong_shape_npy(tmp_path):
    np.save(tmp_path / "flat.npy", np.arange(10.0))
    with pytest.raises(MapError, match="N x 3"):
        load_points(tmp_path / "flat.npy")


def test_unreadable_files(tmp_path):
    with pytest.raises(MapError, match="no such file"):
        load_points(tmp_path / "missing.ply")
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"\x00\x01 not a ply at all")
    with pytest.raises(MapError, match="junk.ply"):
        load_points(junk)
    (tmp_path / "bad.xyz").write_text("1 2 3\n4 five 6\n")
    with pytest.raises(MapError, match="line 2"):
        load_points(tmp_path / "bad.xyz")
    (tmp_path / "short.xyz").write_text("1 2\n")
    with pytest.raises(MapError, match="line 1 has 2"):
        load_points(tmp_path / "short.xyz")
    (tmp_path / "x.las").write_text("")
    with pytest.raises(MapError, match="unknown point-cloud format"):
        load_points(tmp_path / "x.las")
    (tmp_path / "bad.npy").write_bytes(b"garbage")
    with pytest.raises(MapError, match="not a readable .npy"):
        load_points(tmp_path / "bad.npy")
