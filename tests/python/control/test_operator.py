"""The master-device operator model: tremor, motion scaling, workspace, scripted intents."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rmis.control import TOUCH_WORKSPACE, TouchOperator
from rmis.plant.phantom import load_phantom

DT = 0.002


def test_tremor_is_in_the_physiological_band_with_the_requested_rms():
    op = TouchOperator(tremor_amplitude=1e-4, seed=3)
    t = np.arange(20_000) * DT  # 40 s
    x = op.tremor(t)
    assert x.shape == (len(t), 3)
    rms = np.sqrt((x**2).mean(axis=0))
    assert np.allclose(rms, 1e-4, rtol=0.1)
    for axis in range(3):
        spectrum = np.abs(np.fft.rfft(x[:, axis])) ** 2
        freq = np.fft.rfftfreq(len(t), DT)
        band = (freq >= 7.9) & (freq <= 12.1)
        assert spectrum[band].sum() / spectrum.sum() > 0.98
    # The three axes are independent draws.
    assert abs(np.corrcoef(x[:, 0], x[:, 1])[0, 1]) < 0.2


def test_tremor_is_seeded():
    t = np.arange(1000) * DT
    a = TouchOperator(seed=5).tremor(t)
    assert np.array_equal(a, TouchOperator(seed=5).tremor(t))
    assert not np.allclose(a, TouchOperator(seed=6).tremor(t))
    assert np.array_equal(TouchOperator(tremor_amplitude=0.0).tremor(t), np.zeros((1000, 3)))


def test_motion_scaling_maps_the_stylus_back_and_attenuates_tremor():
    intent = np.column_stack([np.linspace(0, 0.02, 500), np.zeros(500), np.full(500, 0.01)])
    op = TouchOperator(scale=0.25, tremor_amplitude=1e-4, seed=1)
    traj = op.drive(intent)
    tremor = op.tremor(traj.t)
    # The stylus moves 1/scale as far as the tip, with the hand's full tremor on top ...
    span = traj.master.max(axis=0) - traj.master.min(axis=0)
    assert span[0] == pytest.approx(0.02 / 0.25, rel=0.02)
    # ... and the tip gets the intent plus the tremor scaled down.
    assert np.allclose(traj.positions - intent, 0.25 * tremor, atol=1e-15)
    assert traj.intent == "path" and np.allclose(traj.t, np.arange(500) * DT)


def test_an_intent_beyond_the_touch_workspace_is_refused():
    kidney = load_phantom("kidney")
    op = TouchOperator(scale=0.5)
    with pytest.raises(ValueError, match=r"^scale: .*workspace.*use scale >="):
        op.sweep_surface(kidney, (0.0, 0.0, 0.05))
    assert TOUCH_WORKSPACE == (0.160, 0.120, 0.070)


def test_follow_path_runs_at_the_speed_and_depth_asked():
    op = TouchOperator(tremor_amplitude=0.0)
    path = np.array([[-0.01, 0.0, 0.0], [0.0, 0.005, 0.0], [0.01, 0.0, 0.0]])
    depth, radius = 0.002, 1e-3
    traj = op.follow_path(path, depth, start=(0.0, 0.0, 0.011), speed=1e-3, probe_radius=radius)
    step = np.linalg.norm(np.diff(traj.positions, axis=0), axis=1)
    # The descent, the path and the lift at 1 mm/s; the transit from the start is faster.
    on_path = np.isclose(traj.positions[:, 2], radius - depth, atol=1e-12)
    assert on_path.sum() > 0.99 * np.linalg.norm(np.diff(path, axis=0), axis=1).sum() / (1e-3 * DT)
    assert step[on_path[1:] & on_path[:-1]].max() <= 1e-3 * DT * (1 + 1e-9)
    assert np.median(step[on_path[1:] & on_path[:-1]]) >= 0.99e-3 * DT  # corners cut a little
    assert np.allclose(traj.positions[on_path][[0, -1], :2], path[[0, -1], :2], atol=1e-12)
    assert traj.positions[0] == pytest.approx([0.0, 0.0, 0.011])
    assert traj.positions[-1, 2] > 0.0  # lifted off at the end


def test_follow_path_presses_along_the_given_normals():
    op = TouchOperator(tremor_amplitude=0.0)
    n = np.array([[1.0, 0.0, 1.0]] * 2) / math.sqrt(2)
    path = np.array([[0.0, 0.0, 0.0], [0.0, 0.002, 0.0]])
    traj = op.follow_path(path, 0.003, normals=n * 7.0, probe_radius=1e-3)
    assert np.allclose(traj.positions[0], path[0] - 0.002 * n[0], atol=1e-12)


def test_sweep_surface_rasters_the_visible_surface_in_light_contact():
    planar = load_phantom("planar")
    op = TouchOperator(tremor_amplitude=0.0)
    traj = op.sweep_surface(planar, (0.0, 0.0, 0.011), spacing=5e-3, margin=3e-3, press=1e-3)
    assert traj.intent == "sweep_surface"
    on = np.isclose(traj.positions[:, 2], 1e-3 - 1e-3, atol=1e-12)  # centre R - press
    d = np.diff(traj.positions, axis=0)
    along_x = np.r_[False, (d[:, 1] == 0.0) & (d[:, 0] != 0.0)] & on
    lines = np.unique(np.round(traj.positions[along_x, 1], 9))
    assert np.allclose(np.diff(lines), 5e-3)
    assert lines[0] == pytest.approx(-0.017) and lines[-1] <= 0.017
    assert traj.positions[on, 0].min() == pytest.approx(-0.017)
    assert traj.positions[on, 0].max() == pytest.approx(0.017)
    # On a curved patch the aim follows the surface height.
    curved = load_phantom("curved")
    traj = op.sweep_surface(curved, (0.0, 0.0, 0.011))
    # The descent ends where the first run of samples at the raster's lowest x ends.
    at_x0 = np.flatnonzero(traj.positions[:, 0] == traj.positions[:, 0].min())
    gaps = np.flatnonzero(np.diff(at_x0) > 1)
    raster = traj.positions[at_x0[gaps[0]] :]
    h = curved.surface.height(raster[:, :2])
    assert np.nanmax(np.abs(raster[:, 2] - (h + 1e-3 - 1e-3))) < 1e-6


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda op: op.follow_path([[0, 0, 0], [0, 0, math.nan]], 0.001), "path"),
        (lambda op: op.follow_path([[0, 0, 0]], 0.001), "path"),
        (lambda op: op.follow_path([[0, 0, 0], [0.01, 0, 0]], -0.001), "depth"),
        (lambda op: op.follow_path([[0, 0, 0], [0.01, 0, 0]], 0.001, speed=0.0), "speed"),
        (lambda op: op.sweep_surface(load_phantom("planar"), (0, 0, math.inf)), "start"),
        (lambda op: op.sweep_surface(load_phantom("planar"), (0, 0, 0.01), margin=0.03), "margin"),
        (lambda op: op.drive(np.zeros((4, 2))), "intent"),
    ],
)
def test_bad_intents_raise_value_errors_naming_the_argument(call, name):
    with pytest.raises(ValueError, match=rf"^{name}"):
        call(TouchOperator())


@pytest.mark.parametrize(
    ("kw", "name"),
    [
        ({"scale": 0.0}, "scale"),
        ({"tremor_amplitude": -1e-5}, "tremor_amplitude"),
        ({"tremor_band": (12.0, 8.0)}, "tremor_band"),
        ({"tremor_band": (8.0, 300.0)}, "tremor_band"),
        ({"seed": 1.5}, "seed"),
    ],
)
def test_bad_operator_settings_are_named(kw, name):
    with pytest.raises(ValueError, match=rf"^{name}"):
        TouchOperator(**kw)
