"""Vehicle kinds the service offers: the built-in one always, PX4 SITL when a build is configured."""
from service.settings import Settings


def test_px4_sitl_vehicle_is_offered_when_a_build_is_configured(monkeypatch, tmp_path):
    monkeypatch.delenv("CORRIDOR_PX4_SITL", raising=False)
    assert [v.kind for v in Settings().vehicles] == ["sim"]
    monkeypatch.setenv("CORRIDOR_PX4_SITL", str(tmp_path))
    kinds = {v.name: v.kind for v in Settings().vehicles}
    assert kinds == {"sim": "sim", "px4-sitl": "px4-sitl"}
