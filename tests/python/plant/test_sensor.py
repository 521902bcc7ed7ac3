"""Force/torque sensor model: noise, drift, spikes, dropouts, sampling, determinism, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rmis.plant.sensor import ForceSensor, SensorSpec, sensor_spec_from_dict

QUIET = {"bias_drift_std": 0.0, "torque_bias_drift_std": 0.0}


def _record(sensor: ForceSensor, n: int, wrench=None, rate: float = 500.0) -> np.ndarray:
    w = np.zeros(6) if wrench is None else np.asarray(wrench, dtype=float)
    return np.array([sensor.measure(w, k / rate) for k in range(n)])


def test_white_noise_statistics():
    spec = SensorSpec(noise_std=0.003, torque_noise_std=2e-5, **QUIET)
    true = np.array([0.1, -0.2, 0.5, 0.01, 0.0, -0.02])
    out = _record(ForceSensor(spec, rng=1), 20000, true)
    err = out - true
    n = len(err)
    # Mean within 4 standard errors, std within 3 % (its standard error is ~0.5 %).
    assert np.all(np.abs(err[:, :3].mean(axis=0)) < 4 * 0.003 / math.sqrt(n))
    assert np.allclose(err[:, :3].std(axis=0), 0.003, rtol=0.03)
    assert np.allclose(err[:, 3:].std(axis=0), 2e-5, rtol=0.03)
    # Independent axes and samples.
    assert abs(np.corrcoef(err[:, 0], err[:, 1])[0, 1]) < 0.05
    assert abs(np.corrcoef(err[:-1, 2], err[1:, 2])[0, 1]) < 0.05


def test_default_spec_is_the_issue_and_nano17_values():
    spec = SensorSpec()
    assert spec.noise_std == 0.003 and spec.rate_hz == 500.0
    assert spec.spike_rate == 0.0 and spec.dropout_rate == 0.0
    assert spec.bias_drift_std > 0.0  # slow drift is on by default


def test_random_walk_drift_variance_grows_linearly():
    sigma = 0.01  # N/sqrt(s)
    spec = SensorSpec(
        noise_std=0.0, torque_noise_std=0.0, bias_drift_std=sigma, bias_drift_tau=math.inf
    )
    out = _record(ForceSensor(spec, rng=2), 20000)
    steps = np.diff(out[:, :3], axis=0)
    # Increments over one sample have variance sigma^2 dt.
    assert np.allclose(steps.std(axis=0), sigma * math.sqrt(0.002), rtol=0.03)
    assert abs(np.corrcoef(steps[:-1, 0], steps[1:, 0])[0, 1]) < 0.05
    # The bias starts at zero (a tared sensor).
    assert np.allclose(out[0], 0.0, atol=5 * sigma * math.sqrt(0.002))


def test_ornstein_uhlenbeck_drift_is_stationary_with_its_time_constant():
    tau = 0.2
    spec = SensorSpec(noise_std=0.0, torque_noise_std=0.0, bias_drift_std=0.01, bias_drift_tau=tau)
    out = _record(ForceSensor(spec, rng=3), 50000)[5000:, :3]  # 100 s, first 10 s dropped
    assert np.allclose(out.std(axis=0), spec.bias_stationary_std, rtol=0.15)
    lag = round(tau / 0.002)
    rho = np.mean([np.corrcoef(out[:-lag, i], out[lag:, i])[0, 1] for i in range(3)])
    assert rho == pytest.approx(math.exp(-1.0), abs=0.08)


def test_spikes_at_their_rate_and_magnitude():
    spec = SensorSpec(spike_rate=50.0, spike_magnitude=1.0, **QUIET)
    out = _record(ForceSensor(spec, rng=4), 20000)
    mag = np.linalg.norm(out[:, :3], axis=1)
    spikes = mag > 0.5
    expected = 20000 * 50.0 / 500.0
    assert abs(spikes.sum() - expected) < 5 * math.sqrt(expected)
    assert np.allclose(mag[spikes], 1.0, atol=0.02)
    # Spikes hit the force only.
    assert np.abs(out[spikes, 3:]).max() < 1e-3


def test_dropouts_at_their_rate_and_length():
    spec = SensorSpec(dropout_rate=10.0, dropout_length=3, **QUIET)
    out = _record(ForceSensor(spec, rng=5), 20000)
    nan = np.isnan(out[:, 0])
    assert np.array_equal(nan, np.isnan(out).all(axis=1))  # a dropout loses the whole sample
    edges = np.diff(np.concatenate([[0], nan.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    lengths = (ends - starts)[ends < len(nan)]  # a run cut by the end of the record is shorter
    assert lengths.min() >= 3
    expected = 20000 * 10.0 / 500.0  # 400 starts; overlaps merge a few
    assert 0.8 * expected < len(starts) <= expected + 5 * math.sqrt(expected)


def test_faults_leave_the_other_samples_unchanged():
    clean = _record(ForceSensor(SensorSpec(), rng=6), 3000)
    faulty = _record(ForceSensor(SensorSpec(spike_rate=20.0, dropout_rate=5.0), rng=6), 3000)
    untouched = ~np.isnan(faulty[:, 0]) & (
        np.linalg.norm(faulty[:, :3] - clean[:, :3], axis=1) < 1e-12
    )
    assert 0.8 * len(clean) < untouched.sum() < len(clean)


def test_same_seed_same_samples_and_other_seed_differs():
    spec = SensorSpec(spike_rate=5.0, dropout_rate=2.0)
    a = _record(ForceSensor(spec, rng=7), 2000)
    b = _record(ForceSensor(spec, rng=np.random.default_rng(7)), 2000)
    c = _record(ForceSensor(spec, rng=8), 2000)
    assert np.array_equal(a, b, equal_nan=True)
    assert not np.allclose(a, c, equal_nan=True)


def test_sample_and_hold_between_samples():
    spec = SensorSpec(rate_hz=100.0)
    s = ForceSensor(spec, rng=9)
    out = _record(s, 50, rate=500.0)  # 500 Hz calls of a 100 Hz sensor
    for k in range(0, 50, 5):
        assert np.all(out[k : k + 5] == out[k])
    assert not np.array_equal(out[0], out[5])
    with pytest.raises(ValueError, match="backwards"):
        s.measure(np.zeros(6), 0.0)


def test_skipped_samples_advance_the_drift():
    spec = SensorSpec(
        noise_std=0.0, torque_noise_std=0.0, bias_drift_std=0.01, bias_drift_tau=math.inf
    )
    dense = _record(ForceSensor(spec, rng=10), 1001)
    sparse = ForceSensor(spec, rng=10)
    sparse.measure(np.zeros(6), 0.0)
    # Jumping to t = 2 s consumes the same 1000 samples of drift as the dense run.
    assert np.array_equal(sparse.measure(np.zeros(6), 2.0), dense[-1])


def test_reset_tares_the_bias():
    spec = SensorSpec(noise_std=0.0, torque_noise_std=0.0, bias_drift_std=0.05)
    s = ForceSensor(spec, rng=11)
    _record(s, 2000)
    assert np.abs(s.bias[:3]).max() > 1e-4
    s.reset()
    assert np.all(s.bias == 0.0)
    assert np.abs(s.measure(np.zeros(6), 0.0)[:3]).max() < 0.01


@pytest.mark.parametrize(
    ("d", "field"),
    [
        ({"noise_std": -1.0}, "sensor.noise_std"),
        ({"noise_std": "loud"}, "sensor.noise_std"),
        ({"rate_hz": 0}, "sensor.rate_hz"),
        ({"rate_hz": math.inf}, "sensor.rate_hz"),
        ({"bias_drift_tau": 0.0}, "sensor.bias_drift_tau"),
        ({"spike_rate": 600.0}, "sensor.spike_rate"),
        ({"dropout_rate": math.nan}, "sensor.dropout_rate"),
        ({"dropout_length": 0}, "sensor.dropout_length"),
        ({"dropout_length": 1.5}, "sensor.dropout_length"),
        ({"noise": 0.1}, "sensor: unknown field"),
    ],
)
def test_spec_validation_names_the_field(d, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        sensor_spec_from_dict(d)


def test_spec_from_dict_accepts_none_rejects_strings_and_custom_field_name():
    assert sensor_spec_from_dict(None) == SensorSpec()
    spec = sensor_spec_from_dict({"noise_std": 5e-3, "rate_hz": 1000, "dropout_length": 2})
    assert spec.noise_std == 0.005 and spec.rate_hz == 1000.0 and spec.dropout_length == 2
    # A spec is strict (rmis reads YAML 1.2 floats, so 5e-3 is never left a string).
    with pytest.raises(ValueError, match=r"sensor\.noise_std: must be a number, got '5e-3'"):
        sensor_spec_from_dict({"noise_std": "5e-3"})
    assert sensor_spec_from_dict({"bias_drift_tau": math.inf}).bias_drift_tau == math.inf
    with pytest.raises(ValueError, match=r"phantom\.sensor\.noise_std"):
        sensor_spec_from_dict({"noise_std": -1}, field="phantom.sensor")
    with pytest.raises(ValueError, match="mapping"):
        sensor_spec_from_dict([1, 2])
    with pytest.raises(ValueError, match="noise_std"):
        SensorSpec(noise_std=-0.1)


def test_measure_rejects_bad_input():
    s = ForceSensor(SensorSpec(), rng=0)
    with pytest.raises(ValueError, match="shape"):
        s.measure(np.zeros(3), 0.0)
    with pytest.raises(ValueError, match="finite"):
        s.measure([0, 0, np.nan, 0, 0, 0], 0.0)
    with pytest.raises(ValueError, match="t: must be finite"):
        s.measure(np.zeros(6), math.inf)
    with pytest.raises(ValueError, match="rng"):
        ForceSensor(SensorSpec(), rng="seed")
