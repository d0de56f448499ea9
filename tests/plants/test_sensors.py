"""Sensors: encoder quantisation, noise and Quanser's velocity estimate."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import signal

from evoctl.errors import ConfigError
from evoctl.plants.heli2dof import THETA_MIN, Heli2DOF, get_params, simulate
from evoctl.plants.sensors import (
    ENCODER_SENSORS,
    IDEAL_SENSORS,
    SensorConfig,
    estimate_velocity,
    measure_angles,
    quantize,
    velocity_filter_coefficients,
)
from tests.oracles import encoder_oracle, velocity_filter_oracle

P = get_params()


def test_encoder_resolutions() -> None:
    res_p, res_y = ENCODER_SENSORS.resolutions
    assert math.degrees(res_p) == pytest.approx(0.0879, abs=5e-5)
    assert math.degrees(res_y) == pytest.approx(0.0439, abs=5e-5)
    assert IDEAL_SENSORS.resolutions == (0.0, 0.0)


@given(
    st.lists(st.floats(-10.0, 10.0), min_size=1, max_size=50),
    st.floats(-1.0, 1.0),
    st.sampled_from([4096, 8192, 1000]),
)
def test_quantize_matches_oracle(angles: list[float], ref: float, counts: int) -> None:
    got = quantize(angles, ref, counts)
    res = 2 * math.pi / counts
    for a, q in zip(angles, got, strict=True):
        assert q == pytest.approx(encoder_oracle(a, ref, counts), abs=1e-12)
        assert a - res - 1e-12 <= q <= a + 1e-12  # at most one count below, never above
        assert abs((q - ref) / res - round((q - ref) / res)) < 1e-6  # whole counts


def test_quantize_validates() -> None:
    with pytest.raises(ConfigError, match="1-D"):
        quantize(np.zeros((2, 2)), 0.0, 4096)
    with pytest.raises(ConfigError, match="counts_per_rev"):
        quantize([0.0], 0.0, 0)


def test_sensor_config_validates() -> None:
    with pytest.raises(ConfigError, match="noise_std"):
        SensorConfig(noise_std=(-1.0, 0.0))
    with pytest.raises(ConfigError, match="noise_std"):
        SensorConfig(noise_std=(math.nan, 0.0))
    with pytest.raises(ConfigError, match="pitch_counts"):
        SensorConfig(pitch_counts=0)
    with pytest.raises(ConfigError, match="velocity_hz"):
        SensorConfig(velocity_hz=0.0)
    assert SensorConfig(noise_std=(0.001, 0)).has_noise and not ENCODER_SENSORS.has_noise


def test_velocity_filter_is_unbiased_for_a_constant_rate() -> None:
    ts = 0.01
    t = np.arange(200) * ts
    rate = 0.7
    est = estimate_velocity((rate * t)[:, None], ts, IDEAL_SENSORS)
    assert est[-1, 0] == pytest.approx(rate, rel=1e-9)
    assert np.allclose(estimate_velocity(np.full((50, 1), 3.0), ts, IDEAL_SENSORS), 0.0)


@pytest.mark.parametrize("ts", [0.001, 0.01])
def test_velocity_filter_follows_the_continuous_filter(ts: float) -> None:
    """Frequency response of the bilinear filter against wc^2 s / (s^2 + 2 zeta wc s + wc^2)."""
    wc = 2 * math.pi * 20.0
    b, a = velocity_filter_coefficients(ts)
    assert a[0] == 1.0 and sum(b) == pytest.approx(0.0, abs=1e-12)  # no output at rest
    w = 2 * math.pi * np.array([0.1, 1.0, 3.0])
    _, h_d = signal.freqz(b, a, worN=w * ts)
    s = 1j * w
    h_c = wc**2 * s / (s**2 + 2 * 0.85 * wc * s + wc**2)
    assert np.allclose(h_d, h_c, rtol=0.02)


@pytest.mark.parametrize("ts", [0.0005, 0.001, 0.01, 0.05])
@pytest.mark.parametrize("hz, zeta", [(20.0, 0.85), (5.0, 0.5), (50.0, 1.2)])
def test_velocity_filter_equals_scipy_bilinear_transform(ts: float, hz: float, zeta: float) -> None:
    """The closed-form Tustin coefficients are scipy.signal.cont2discrete's."""
    wc = 2 * math.pi * hz
    num, den, _ = signal.cont2discrete(
        ([wc * wc, 0.0], [1.0, 2.0 * zeta * wc, wc * wc]), ts, method="bilinear"
    )
    b, a = velocity_filter_coefficients(ts, hz, zeta)
    assert np.allclose(b, np.ravel(num) / den[0], rtol=1e-12, atol=1e-9)
    assert np.allclose(a, np.ravel(den) / den[0], rtol=1e-12, atol=1e-12)


def test_plant_readings_match_batch_sensors(rng: np.random.Generator) -> None:
    """Heli2DOF's quantised readings and rate estimates equal the batch functions on its states."""
    n = 400
    ts = 0.01
    t = np.arange(n) * ts
    u = np.column_stack([np.linspace(0, 20, n), np.linspace(-5, 5, n)])
    plant = Heli2DOF(P)
    readings = [plant.measure()]
    states = [plant.state]
    for k in range(n - 1):
        plant.step(u[k], ts)
        readings.append(plant.measure())
        states.append(plant.state)
    readings = np.array(readings)
    states = np.array(states)
    assert np.allclose(states, simulate(P, t, u).states, rtol=0, atol=1e-12)
    angles = measure_angles(states, ENCODER_SENSORS)
    assert np.allclose(readings[:, :2], angles, rtol=0, atol=1e-14)
    assert readings[0, 0] == THETA_MIN
    b, a = velocity_filter_coefficients(ts)
    for j in range(2):
        rates = velocity_filter_oracle((angles[1:, j] - angles[0, j]).tolist(), b, a)
        assert np.allclose(readings[1:, 2 + j], rates, rtol=1e-10, atol=1e-10)
    # the estimate tracks the true rate once the helicopter flies (filter delay ~ 13 ms)
    flying = states[:, 0] > THETA_MIN + 0.2
    assert flying.sum() > 50
    lagged = np.abs(readings[flying, 3] - states[flying, 3])
    assert np.median(lagged) < 0.05 * np.max(np.abs(states[:, 3]))


def test_noise_is_seeded_and_sized() -> None:
    sigma = math.radians(0.1)
    cfg = SensorConfig(noise_std=(sigma, 2 * sigma))

    def run(seed: int) -> np.ndarray:
        plant = Heli2DOF(P, sensors=cfg, rng=np.random.default_rng(seed))
        out = []
        for _ in range(3000):
            plant.step((0.0, 0.0), 0.01)
            out.append(plant.measure()[:2])
        return np.array(out)

    a, b, c = run(1), run(1), run(2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    # at rest on the stop the quantised angle is exact, so the spread is the noise alone
    assert np.std(a[:, 0]) == pytest.approx(sigma, rel=0.1)
    assert np.std(a[:, 1]) == pytest.approx(2 * sigma, rel=0.1)
    assert np.mean(a[:, 0]) == pytest.approx(THETA_MIN, abs=3 * sigma / math.sqrt(3000) * 3)
    batch = measure_angles(np.zeros((5000, 4)), cfg, rng=np.random.default_rng(3), ref=(0, 0))
    assert np.std(batch[:, 1]) == pytest.approx(2 * sigma, rel=0.1)
    with pytest.raises(ConfigError, match="rng"):
        measure_angles(np.zeros((5, 4)), cfg)
