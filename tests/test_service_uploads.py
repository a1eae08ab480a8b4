"""Issue 9 items 4, 8 and 16 (uploads) against a real server: a truncated PLY is refused (it
was a map with half its obstacles), XYZ text is parsed in numpy chunks and still names the bad
line, a complex ``.npy`` and unsafe file names are refused."""
from __future__ import annotations

import io

import numpy as np
import pytest

from service.testing import ServerProcess

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights


@pytest.fixture(scope="module")
def c(tmp_path_factory):
    with ServerProcess(tmp_path_factory.mktemp("uploads"), workers=1,
                       env={"CORRIDOR_MAX_UPLOAD_BYTES": str(8_000_000)}) as s, s.client(timeout=120) as client:
        yield client


def _ply_binary(n_header: int, n_body: int) -> bytes:
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {n_header}\nproperty float x\n"
            "property float y\nproperty float z\nend_header\n").encode()
    pts = np.random.default_rng(0).uniform(0, 5, (n_body, 3)).astype("<f4")
    return head + pts.tobytes()


@pytest.mark.slow
def test_truncated_ply_is_refused(c):
    r = c.post("/maps", files={"file": ("cut.ply", _ply_binary(5000, 2500))}, data={"resolution": "0.25"})
    assert r.status_code == 400 and "truncated" in r.json()["detail"] and "5000" in r.json()["detail"], r.text
    ascii_cut = b"ply\nformat ascii 1.0\nelement vertex 100\nproperty float x\nproperty float y\nproperty float z\n" \
                b"end_header\n" + b"1 2 3\n" * 50
    r = c.post("/maps", files={"file": ("cut2.ply", ascii_cut)}, data={"resolution": "0.25"})
    assert r.status_code == 400 and "truncated" in r.json()["detail"], r.text
    r = c.post("/maps", files={"file": ("whole.ply", _ply_binary(5000, 5000))}, data={"resolution": "0.25"})
    assert r.status_code == 201, r.text


@pytest.mark.slow
def test_xyz_bad_line_is_named_past_the_first_chunk(c):
    from mapping.loaders import XYZ_CHUNK_LINES

    n = XYZ_CHUNK_LINES + 1000
    lines = [f"{i % 50 * 0.1:.1f} {i % 7 * 0.3:.1f} {i % 11 * 0.2:.1f}" for i in range(n)]
    bad = XYZ_CHUNK_LINES + 500
    lines[bad - 1] = "1.0 oops 2.0"
    r = c.post("/maps", files={"file": ("scan.xyz", "\n".join(lines).encode())}, data={"resolution": "0.25"})
    assert r.status_code == 400 and f"line {bad}" in r.json()["detail"], r.text
    lines[bad - 1] = "1.0 2.0 2.0 255 0 0"  # extra columns (colour) are fine
    r = c.post("/maps", files={"file": ("scan.xyz", "\n".join(lines).encode())}, data={"resolution": "0.25"})
    assert r.status_code == 201, r.text


def test_complex_npy_and_unsafe_names_are_refused(c):
    buf = io.BytesIO()
    np.save(buf, np.ones((10, 3), complex))
    r = c.post("/maps", files={"file": ("c.npy", buf.getvalue())})
    assert r.status_code == 400 and "numbers" in r.json()["detail"], r.text
    for name in ("bad\x01name.xyz", ".hidden.xyz", "a" * 200 + ".xyz"):
        r = c.post("/maps", files={"file": (name, b"1 2 3\n")})
        assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["body", "file"], (name, r.text)
    r = c.post("/maps", files={"file": ("ok.xyz", b"1 2 3\n")}, data={"name": "../../etc"})
    assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["body", "name"]
