"""The closed loop on the plant: force tracking, the RCM, determinism, logs and safety faults."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rmis.control import (
    MODES,
    ControllerParams,
    RcmImpedanceController,
    RunLog,
    TouchOperator,
    Trajectory,
    controller_for,
    run,
)
from rmis.plant.contact import ContactParams
from rmis.plant.plant import Plant, PlantConfig
from rmis.plant.sensor import SensorSpec

HOMOGENEOUS = ContactParams(inclusions=False)  # no tumour table to build: the loop is the point
# A sensor without noise or drift, so a force threshold test reads the true force.
QUIET = SensorSpec(
    noise_std=0.0, torque_noise_std=0.0, bias_drift_std=0.0, torque_bias_drift_std=0.0
)
F_REF = 0.3  # N
TOLERANCE = 0.03  # N: light-contact force tracking on the raster lines (10 % of F_ref)
RCM_MAX = 1e-4  # m, the bound


def _plant(name="planar", sensor=None, seed=0) -> Plant:
    return Plant(name, PlantConfig(seed=seed, sensor=sensor), HOMOGENEOUS)


def _sweep(plant: Plant, seconds: float, speed: float = 5e-3, seed: int = 0) -> Trajectory:
    plant.reset()
    op = TouchOperator(seed=seed)
    return op.sweep_surface(plant.phantom, plant.state.tip_position, speed=speed).head(seconds)


def _raster_start(traj: Trajectory) -> int:
    """First tick of the raster on the planar phantom: the descent has reached the surface."""
    return int(np.flatnonzero(traj.positions[:, 2] < 2e-4)[0])


@pytest.fixture(scope="module")
def planar():
    with _plant() as p:
        yield p


@pytest.fixture(scope="module")
def sweep_log(planar):
    traj = _sweep(planar, 6.5)
    ctrl = controller_for(planar, params=ControllerParams.light_contact(F_REF))
    return traj, run(planar, ctrl, traj)


def test_light_contact_sweep_tracks_the_force_reference(planar, sweep_log):
    traj, log = sweep_log
    assert log.fault == "none" and len(log.t) == len(traj)
    # After touching down and 1 s of raster, every tick is in contact and within tolerance.
    k0 = _raster_start(traj) + 500
    assert log.t[-1] - log.t[k0] > 1.0
    fz = log.force[k0:, 2]
    assert log.in_contact[k0:].all()
    assert np.abs(fz - F_REF).max() <= TOLERANCE
    assert abs(fz.mean() - F_REF) <= 0.005
    assert set(log.modes) == {"tracking"}
    assert np.max(log.rcm_error) <= RCM_MAX


def test_the_tip_follows_the_operator_sideways(planar, sweep_log):
    traj, log = sweep_log
    k0 = _raster_start(traj) + 500
    lateral = np.linalg.norm(log.tip_position[k0:, :2] - traj.positions[k0:, :2], axis=1)
    # Friction (mu 0.3 at 0.3 N) over the 400 N/m lateral stiffness: a fraction of a millimetre.
    assert lateral.max() < 0.5e-3


@pytest.mark.parametrize("name", ["curved", "kidney"])
def test_rcm_error_stays_below_a_tenth_of_a_millimetre_on_the_builtin_phantoms(name):
    with _plant(name) as plant:
        plant.reset()
        op = TouchOperator(seed=1, scale=0.8)
        traj = op.sweep_surface(plant.phantom, plant.state.tip_position, speed=10e-3).head(4.0)
        ctrl = controller_for(plant, params=ControllerParams.light_contact())
        log = run(plant, ctrl, traj)
    assert log.fault == "none"
    assert log.in_contact.any()
    assert np.max(log.rcm_error) <= RCM_MAX


def test_runs_are_deterministic(planar):
    traj = _sweep(planar, 1.2)
    logs = []
    for _ in range(2):
        ctrl = controller_for(planar, params=ControllerParams.light_contact())
        logs.append(run(planar, ctrl, traj))
    a, b = logs
    for name in ("q", "q_command", "tip_position", "wrench", "force", "rcm_error", "mode"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_log_round_trips_through_npz_and_csv(planar, tmp_path):
    traj = _sweep(planar, 0.2)
    ctrl = controller_for(planar)
    log = run(planar, ctrl, traj)
    back = RunLog.from_npz(log.to_npz(tmp_path / "log.npz"))
    assert np.array_equal(back.q, log.q) and np.array_equal(back.mode, log.mode)
    assert back.fault == log.fault and back.retractions == log.retractions
    lines = log.to_csv(tmp_path / "log.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[0] == "t" and header[-2:] == ["mode", "in_contact"]
    assert "rcm_error" in header and "wrench_fz" in header and "q_6" in header
    assert len(lines) == len(log.t) + 1
    first = lines[1].split(",")
    assert float(first[0]) == log.t[0] and first[-2] in MODES


def test_run_rejects_bad_trajectories(planar):
    ctrl = controller_for(planar)
    with pytest.raises(ValueError, match=r"^trajectory"):
        run(planar, ctrl, np.zeros((5, 2)))
    with pytest.raises(ValueError, match=r"^positions"):
        Trajectory(t=np.arange(3) * 0.002, positions=[[0, 0, math.nan]] * 3)
    with pytest.raises(ValueError, match=r"^controller"):
        run(
            planar,
            RcmImpedanceController(planar.kinematics, (0, 0, 1), dt=0.001),
            [[0, 0, 0]],
        )


# ----------------------------------------------------------------------------- safety


def test_force_limit_holds_then_retracts_and_overshoots_by_at_most_one_tick():
    limit = 0.35  # N: 2 N would need the probe ~18 mm deep in this 15 mm soft layer
    # With the tumour in the contact model: crossing it at constant depth raises the force.
    with Plant("planar", PlantConfig(seed=0, sensor=QUIET)) as plant:
        plant.reset()
        op = TouchOperator(seed=0, tremor_amplitude=0.0)
        path = np.array([[-0.012, -0.001, 0.0], [0.012, -0.001, 0.0]])  # across the tumour
        traj = op.follow_path(path, 0.006, start=plant.state.tip_position, speed=10e-3)
        ctrl = controller_for(plant, params=ControllerParams(force_limit=limit))
        log = run(plant, ctrl, traj)
    f = np.linalg.norm(log.force, axis=1)
    measured = np.linalg.norm(log.wrench[:, :3], axis=1)
    one_tick = np.abs(np.diff(f)).max()
    assert log.fault == "none"
    assert log.retractions >= 1 and "retracting" in log.modes
    assert f.max() > limit  # it did get there
    assert measured.max() <= limit + one_tick
    assert f.max() <= limit + one_tick
    assert f.max() - limit < 1e-3  # measured: the hold leaves the tip creeping, not advancing
    assert np.max(log.rcm_error) <= RCM_MAX
    # While retracting, the tip backs out along the shaft (toward the trocar, up here).
    k = np.flatnonzero(log.mode == MODES.index("retracting"))
    first = k[0]
    assert log.tip_command[first + 10, 2] > log.tip_command[first, 2]
    assert "tracking" in log.modes[first:]  # and resumes


def test_force_spikes_trigger_retraction_not_a_fault():
    spikes = SensorSpec(noise_std=0.003, spike_rate=2.0, spike_magnitude=3.0)
    with _plant(sensor=spikes) as plant:
        traj = _sweep(plant, 4.0)
        ctrl = controller_for(plant, params=ControllerParams.light_contact())
        log = run(plant, ctrl, traj)
    measured = np.linalg.norm(log.wrench[:, :3], axis=1)
    assert (measured > 2.0).any()  # the plant did inject spikes past the limit
    assert log.fault == "none" and log.retractions >= 1
    first = log.modes.index("retracting")
    assert "tracking" in log.modes[first:]  # it recovers
    assert np.linalg.norm(log.force, axis=1).max() <= 2.0
    assert np.max(log.rcm_error) <= RCM_MAX


def test_sensor_dropout_faults_and_holds_the_last_command():
    dropouts = SensorSpec(dropout_rate=1.0, dropout_length=3)
    with _plant(sensor=dropouts, seed=3) as plant:
        traj = _sweep(plant, 4.0)
        ctrl = controller_for(plant, params=ControllerParams.light_contact())
        log = run(plant, ctrl, traj)
        reason = ctrl.state.fault_reason
    nan_ticks = np.flatnonzero(~np.isfinite(log.wrench).all(axis=1))
    assert len(nan_ticks)  # the plant did drop samples
    assert log.fault == "non_finite_wrench" and reason.startswith("wrench_measured")
    # The controller sees a sample on the tick after it is logged; from then on it holds.
    k = int(nan_ticks[0]) + 1
    assert log.modes[k] == "fault" and log.modes[k - 1] != "fault"
    assert (log.q_command[k:] == log.q_command[k]).all()
    assert np.abs(log.q[-1] - log.q_command[k]).max() < 1e-4  # the arm settled on it
    assert np.linalg.norm(log.force, axis=1).max() <= 2.0
