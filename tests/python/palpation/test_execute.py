"""Executing sweep plans through the controller on the plant (rmis.palpation.execute)."""

from __future__ import annotations

import numpy as np
import pytest

from rmis.control import controller_for
from rmis.palpation import raster_paths
from rmis.palpation.execute import Execution, SweepRecord, execute_plan, palpation_params
from rmis.plant import Plant, PlantConfig
from rmis.plant.phantom import load_phantom
from rmis.plant.sensor import SensorSpec

# A 20 x 20 mm plane with one walled tumour (a disc 8 mm across, 3 mm thick, 2 mm down).
SMALL = {
    "name": "small-disc",
    "surface": {"kind": "plane", "size": [0.02, 0.02], "thickness": 0.015},
    "material": {"youngs_modulus": 30e3, "poisson_ratio": 0.49, "friction": 0.3},
    "tumours": [
        {
            "shape": "disc",
            "center": [0.0, 0.0],
            "radius": 0.004,
            "depth": 0.002,
            "height": 0.003,
            "youngs_modulus": 60e3,
        }
    ],
}
FAST = dict(speed=5e-3, travel_speed=20e-3, dwell=0.5)


@pytest.fixture(scope="module")
def phantom():
    return load_phantom(SMALL)


@pytest.fixture(scope="module")
def plan(phantom):
    # Three lines 15 mm long: y = -5, 0, +5 mm (two pass beside the disc, one across its middle).
    return raster_paths(phantom.surface, spacing=5e-3, margin=2.5e-3)


@pytest.fixture(scope="module")
def execution(phantom, plan):
    with Plant(phantom, PlantConfig(seed=3)) as plant:
        return execute_plan(plan, plant, **FAST)


def test_records_follow_the_plan_at_depth(plan, execution):
    assert isinstance(execution, Execution) and execution.ok
    assert len(execution) == len(plan) == 3
    for rec, path in zip(execution, plan.paths, strict=True):
        assert isinstance(rec, SweepRecord) and rec.path is path
        # One sample per 0.1 mm of commanded path, each the mean of ~10 ticks at 5 mm/s.
        assert len(rec) == pytest.approx(path.length / 1e-4, abs=2)
        assert np.all(rec.counts >= 1) and rec.counts.sum() == pytest.approx(
            path.length / (5e-3 * 0.002), abs=2
        )
        assert np.all(np.diff(rec.t) > 0)
        # The measured probe point stays on the offset surface: 3 mm down, less the admittance's
        # yield (F / K = 0.2 N / 2000 N/m = 0.1 mm).
        depth = -rec.positions[:, 2]
        assert np.all((depth > 2.8e-3) & (depth < 3.0e-3))
        # ... and on the path's line in the top view.
        assert np.abs(rec.positions[:, 1] - path.points[0, 1]).max() < 0.1e-3
        np.testing.assert_allclose(rec.tip - rec.positions, 1e-3 * rec.normals, atol=1e-12)


def test_the_tumour_raises_the_normal_force(execution):
    middle = execution[1]
    x = middle.positions[:, 0]
    over = middle.force[np.abs(x) < 2e-3].mean()
    beside = middle.force[np.abs(x) > 6.5e-3].mean()
    assert 0.15 < beside < 0.3  # a 3 mm indentation of 30 kPa tissue
    assert over > beside + 0.02
    # Pressing straight down: the force on the probe points up, and the map value is it.
    w = np.vstack([r.wrench for r in execution])
    f = np.concatenate([r.force for r in execution])
    np.testing.assert_allclose(w[:, 2], f, atol=2e-3)
    assert np.abs(w[:, :2]).max() < 0.1  # friction while sliding, a fraction of the normal force


def test_totals(plan, execution):
    assert execution.duration == pytest.approx(execution.sweep_time + execution.travel_time)
    sweep = plan.sweep_length / 5e-3 + 3 * 0.5
    assert execution.sweep_time == pytest.approx(sweep, abs=0.05)
    assert execution.travel_time > plan.travel_length / 20e-3  # plus the transit from home
    assert execution.max_rcm_error < 1e-4
    assert execution.retractions == 0
    s = execution.samples()
    assert len(s["force"]) == sum(len(r) for r in execution)
    assert s["positions"].shape == (len(s["force"]), 3) and s["wrench"].shape[1] == 6


def test_force_is_the_measured_sensor_reading_not_the_true_force(phantom, plan):
    # A noisy sensor and every tick kept: the samples scatter by the sensor's noise, which the
    # plant's true contact force does not have.
    noisy = SensorSpec(noise_std=0.02)
    roi = [[-0.006, -0.001], [0.006, -0.001], [0.006, 0.001], [-0.006, 0.001]]
    sub = raster_paths(phantom.surface, spacing=4e-3, roi=roi)
    with Plant(phantom, PlantConfig(seed=1, sensor=noisy)) as plant:
        ex = execute_plan(sub, plant, bin_length=None, **FAST)
    f = ex[0].force
    assert np.all(ex[0].counts == 1)
    step = np.diff(f)
    assert 0.015 < step.std() / np.sqrt(2) < 0.025


def test_tare_removes_the_sensor_bias(phantom, plan):
    # A sensor whose bias wanders fast: untared, the map would carry it.
    drifting = SensorSpec(noise_std=0.0, bias_drift_std=0.02, bias_drift_tau=1e9)
    forces = {}
    for tare in (True, False):
        with Plant(phantom, PlantConfig(seed=4, sensor=drifting)) as plant:
            ex = execute_plan(plan, plant, tare=tare, **FAST)
        forces[tare] = ex[0].force[:5].mean()
    with Plant(
        phantom, PlantConfig(seed=4, sensor=SensorSpec(noise_std=0.0, bias_drift_std=0.0))
    ) as plant:
        clean = execute_plan(plan, plant, **FAST)[0].force[:5].mean()
    assert abs(forces[True] - clean) < abs(forces[False] - clean)
    assert abs(forces[True] - clean) < 0.02


def test_execution_is_deterministic(phantom, plan, execution):
    with Plant(phantom, PlantConfig(seed=3)) as plant:
        again = execute_plan(plan, plant, **FAST)
    for a, b in zip(execution, again, strict=True):
        np.testing.assert_array_equal(a.force, b.force)
        np.testing.assert_array_equal(a.positions, b.positions)
    with Plant(phantom, PlantConfig(seed=4)) as plant:
        other = execute_plan(plan, plant, **FAST)
    assert not np.array_equal(execution[0].force, other[0].force)


def test_profile_is_in_the_path_coordinate(execution):
    rec = execution[1]
    lengths, force = rec.profile()
    np.testing.assert_allclose(lengths, rec.path.coordinate_of(rec.positions, rec.normals))
    assert lengths[0] == pytest.approx(0.0, abs=0.2e-3)
    assert lengths[-1] == pytest.approx(rec.path.length, abs=0.2e-3)
    np.testing.assert_array_equal(force, rec.force)


def test_bad_arguments(phantom, plan):
    with Plant(phantom, PlantConfig(seed=0)) as plant:
        with pytest.raises(ValueError, match="plan"):
            execute_plan(plan.paths, plant)
        with pytest.raises(ValueError, match="speed"):
            execute_plan(plan, plant, speed=0.0)
        with pytest.raises(ValueError, match="travel_speed"):
            execute_plan(plan, plant, travel_speed=-1.0)
        with pytest.raises(ValueError, match="bin_length"):
            execute_plan(plan, plant, bin_length=0.0)
        with pytest.raises(ValueError, match="dwell"):
            execute_plan(plan, plant, dwell=-1.0)
        with pytest.raises(ValueError, match="controller"):
            ctrl = controller_for(plant, params=palpation_params())
            ctrl.dt = 0.001
            execute_plan(plan, plant, ctrl)
    with pytest.raises(ValueError, match="stiffness"):
        palpation_params(stiffness=0.0)
