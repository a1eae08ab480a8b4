"""A map deleted between the router's check and the registry's read (a ``DELETE /maps/{id}`` at
the same moment as a ``GET /maps/{id}`` or ``/voxels``) is a 404 saying so, not a TypeError (a
500), and the background octree warm-up skips it. The race is made deterministic: the store
answers the router's read and then, like a concurrent DELETE, forgets the map."""
from __future__ import annotations

import pytest
from fastapi import HTTPException

from service.maps import MapRegistry
from service.routers.maps import get_map, get_voxels
from service.store import Store


class _DeletedAfterFirstRead(Store):
    """The map exists for the first ``get_map`` only."""

    def __init__(self, path) -> None:
        super().__init__(path)
        self.reads = 0

    def get_map(self, id_: str):
        self.reads += 1
        return super().get_map(id_) if self.reads == 1 else None


class _Jobs:
    @staticmethod
    def run_task(fn, *args):
        return fn(*args)


@pytest.fixture()
def store(tmp_path):
    s = _DeletedAfterFirstRead(tmp_path / "corridor.db")
    (tmp_path / "m.npz").write_bytes(b"")
    s.add_map("m1", "tunnel", "uploaded", str(tmp_path / "m.npz"), {})
    return s


def test_get_map_of_a_map_deleted_meanwhile_is_404(store, tmp_path):
    with pytest.raises(HTTPException) as exc:
        get_map("m1", store, MapRegistry(store, tmp_path), _Jobs())
    assert exc.value.status_code == 404 and "deleted" in exc.value.detail


def test_voxels_of_a_map_deleted_meanwhile_is_404(store, tmp_path):
    with pytest.raises(HTTPException) as exc:
        get_voxels("m1", store, MapRegistry(store, tmp_path), _Jobs(), max_points=100)
    assert exc.value.status_code == 404 and "deleted" in exc.value.detail
