"""The simulated localisation's error model (flight.odometry_model): the statistics each error
term is documented to have, drawn over many measurements, and the configuration's refusals."""
from __future__ import annotations

import math

import numpy as np
import pytest

from flight.errors import ProfileError
from flight.odometry_model import Dropouts, ErrorProcess, OdometryErrorModel, Region, TimeWindow

DT = 0.02  # 50 Hz


def draw(model: OdometryErrorModel, n: int, speed_m_s: float = 0.0) -> np.ndarray:
    p = ErrorProcess(model)
    return np.array([p.step(DT, speed_m_s * DT) for _ in range(n)])


def test_white_noise_has_the_configured_std_and_no_mean():
    m = OdometryErrorModel(noise_m=0.03, noise_z_m=0.05, bias_sigma_m=0.0, seed=3)
    e = draw(m, 20000)
    assert np.allclose(e.std(axis=0), [0.03, 0.03, 0.05], rtol=0.03)
    assert np.all(np.abs(e.mean(axis=0)) < 0.001)
    lag1 = [np.corrcoef(e[:-1, k], e[1:, k])[0, 1] for k in range(3)]
    assert max(abs(c) for c in lag1) < 0.03          # white: successive errors uncorrelated


def test_bias_is_bounded():
    m = OdometryErrorModel(noise_m=0.0, noise_z_m=0.0, bias_sigma_m=0.02, bias_tau_s=0.2, bias_max_m=0.03, seed=1)
    e = draw(m, 30000)                                # 600 s = 3000 time constants
    assert np.max(np.abs(e)) <= 0.03 + 1e-12
    assert np.max(np.abs(e)) > 0.029                  # the bound is reached, so it is what bounds it


def test_unbounded_bias_has_the_configured_std_and_time_constant():
    m = OdometryErrorModel(noise_m=0.0, noise_z_m=0.0, bias_sigma_m=0.02, bias_tau_s=0.2, bias_max_m=0.0, seed=2)
    e = draw(m, 30000)
    assert np.allclose(e.std(axis=0), 0.02, rtol=0.1)
    lag = int(0.2 / DT)
    c = np.mean([np.corrcoef(e[:-lag, k], e[lag:, k])[0, 1] for k in range(3)])
    assert abs(c - math.exp(-1.0)) < 0.05             # first-order Gauss-Markov: exp(-lag / tau)


def test_drift_grows_with_distance_as_the_figure_says():
    m = OdometryErrorModel.preset("odometry", noise_m=0.0, noise_z_m=0.0, drift_pct=1.0)
    finals = {25: [], 100: []}
    for seed in range(300):
        p = ErrorProcess(m.model_copy(update={"seed": seed}))
        for k in range(1, 101):                       # 1 m steps
            e = p.step(1.0, 1.0)
            if k in finals:
                finals[k].append(e)
    rms100 = math.sqrt(np.mean(np.sum(np.square(finals[100]), axis=1)))
    rms25 = math.sqrt(np.mean(np.sum(np.square(finals[25]), axis=1)))
    assert rms100 == pytest.approx(1.0, rel=0.12)     # 1 % of 100 m, 3-D RMS
    assert rms25 == pytest.approx(0.5, rel=0.15)      # random walk: sqrt of the distance
    p = ErrorProcess(m)
    assert all(np.all(p.step(1.0, 0.0) == 0.0) for _ in range(100))   # hovering does not drift


def test_map_localisation_does_not_drift():
    m = OdometryErrorModel(seed=5)
    e = draw(m, 20000, speed_m_s=5.0)                 # 2 km flown
    assert np.max(np.abs(e[-2000:])) < m.bias_max_m + 6 * m.noise_m
    assert m.position_std(2000.0).tolist() == m.position_std(0.0).tolist()


def test_latency_stays_within_its_jitter():
    p = ErrorProcess(OdometryErrorModel(latency_s=0.08, latency_jitter_s=0.01))
    lat = np.array([p.latency() for _ in range(20000)])
    assert lat.min() >= 0.07 and lat.max() <= 0.09
    assert lat.mean() == pytest.approx(0.08, abs=0.0005)


def test_dropouts_by_window_after_arming_and_by_region():
    m = OdometryErrorModel(dropouts=[TimeWindow(start_s=10, end_s=12.5)],
                           dropout_regions=[Region(lo=(2, -1, 0), hi=(6, 1, 3))])
    d = Dropouts(m)
    here = np.zeros(3)
    assert d.lost(None, here) is None                 # before arming no window applies
    assert d.lost(9.99, here) is None
    assert d.lost(10.0, here) == "window"
    assert d.lost(12.49, here) == "window"
    assert d.lost(12.5, here) is None
    assert d.lost(None, np.array([4.0, 0.5, 1.0])) == "region"
    assert d.lost(3.0, np.array([4.0, 1.5, 1.0])) is None


@pytest.mark.parametrize("fields, where", [
    ({"dropouts": [{"start_s": 5, "end_s": 4}]}, "dropouts.0"),
    ({"dropout_regions": [{"lo": [0, 0, 0], "hi": [1, -1, 1]}]}, "dropout_regions.0"),
    ({"rate_hz": 100}, "rate_hz"),
    ({"max_dropout_s": 6}, "max_dropout_s"),
    ({"noise_m": -0.1}, "noise_m"),
    ({"bogus": 1}, "bogus"),
])
def test_bad_models_are_refused_naming_the_field(fields, where):
    with pytest.raises(ProfileError, match=where):
        OdometryErrorModel.create(**fields)


def test_presets():
    assert OdometryErrorModel.preset("map") == OdometryErrorModel()
    odo = OdometryErrorModel.preset("odometry")
    assert odo.drift_pct > 0 and odo.bias_sigma_m == 0.0
    with pytest.raises(ProfileError, match="preset"):
        OdometryErrorModel.preset("slam")   # type: ignore[arg-type]


def test_the_velocity_noise_has_its_own_stream_and_the_boot_parameters_fuse_it():
    from flight.odometry import gps_denied_params
    from flight.odometry_model import ErrorProcess

    with_v, without = ErrorProcess(OdometryErrorModel(seed=5)), ErrorProcess(OdometryErrorModel(seed=5, velocity_noise_m_s=0.0))
    pos_a, pos_b, vel = [], [], []
    for _ in range(2000):
        pos_a.append(with_v.step(0.02, 0.02))
        vel.append(with_v.velocity_noise())
        pos_b.append(without.step(0.02, 0.02))
        assert not without.velocity_noise().any()
    assert np.array_equal(pos_a, pos_b)          # the position errors of a seed do not depend on the velocity
    assert abs(np.std(vel) - 0.05) < 0.005 and abs(np.mean(vel)) < 0.005
    assert gps_denied_params(OdometryErrorModel())["EKF2_EV_CTRL"] == 7          # position and velocity
    assert gps_denied_params(OdometryErrorModel(velocity_noise_m_s=0.0))["EKF2_EV_CTRL"] == 3
