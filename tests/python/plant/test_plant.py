"""The plant loop: time, servo tracking, frames, contact through the sensor, RCM, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rmis.plant.contact import ContactParams
from rmis.plant.plant import Plant, PlantConfig, PlantState
from rmis.plant.robot import SENSOR_OFFSET, quat_matrix, rcm_error
from rmis.plant.sensor import SensorSpec

R = 1e-3  # ball radius
NO_TABLE = ContactParams(inclusions=False)  # homogeneous tissue: no per-phantom table to build


def _go(plant: Plant, target, duration: float = 0.3, hold: float = 0.2) -> list[PlantState]:
    """Move the ball centre in a straight line to ``target`` (IK every 5 ticks), then hold."""
    start = plant.state.tip_position.copy()
    n = max(round(duration / plant.dt), 5)
    q = plant.state.q
    states = []
    for k in range(1, n + 1):
        if k % 5 == 0 or k == 1 or k == n:
            q = plant.ik(start + (np.asarray(target) - start) * min(k / n, 1.0), q0=q)
        states.append(plant.step(q))
    for _ in range(round(hold / plant.dt)):
        states.append(plant.step(q))
    return states


@pytest.fixture(scope="module")
def plant():
    with Plant("planar", PlantConfig(seed=1), NO_TABLE) as p:
        yield p


def test_step_advances_two_ms_and_returns_a_full_state(plant):
    s0 = plant.reset()
    assert s0.t == 0.0
    s1 = plant.step(plant.home_q)
    s2 = plant.step(plant.home_q)
    assert s1.t == pytest.approx(0.002) and s2.t == pytest.approx(0.004)
    for name, shape in (
        ("q", 6),
        ("qd", 6),
        ("tip_position", 3),
        ("tip_orientation", 4),
        ("tip_velocity", 3),
        ("wrench", 6),
        ("true_wrench", 6),
        ("true_force", 3),
    ):
        assert getattr(s2, name).shape == (shape,), name
    assert np.linalg.norm(s2.tip_orientation) == pytest.approx(1.0)
    with pytest.raises(AttributeError):
        s2.t = 1.0  # frozen


def test_home_pose_is_vertical_through_the_trocar_above_the_surface(plant):
    s = plant.reset()
    assert np.allclose(plant.trocar, [0.0, 0.0, 0.10], atol=1e-12)
    assert np.allclose(s.tip_position, [0.0, 0.0, R + plant.config.home_clearance], atol=1e-6)
    assert np.allclose(quat_matrix(s.tip_orientation)[:, 2], [0.0, 0.0, -1.0], atol=1e-6)
    assert s.rcm_error < 1e-6 and not s.in_contact
    assert np.all(s.true_force == 0.0)


def test_position_control_tracks_a_small_step(plant):
    plant.reset()
    q_cmd = plant.home_q + 0.004 * np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
    err = np.array([plant.step(q_cmd).q - q_cmd for _ in range(50)])
    # Within 2e-5 rad of the command after 50 ms, no overshoot beyond that, and it stays there.
    assert np.abs(err[25:]).max() < 2e-5
    assert np.all(err[:, ::2] <= 2e-5) and np.all(err[:, 1::2] >= -2e-5)
    # The heavy joints are effort-limited: a servo, not a teleport.
    assert np.abs(err[0, :3]).min() > 1e-3 and np.abs(err[5, :3]).min() > 1e-4


def test_joint_speed_limit_slews_large_commands(plant):
    plant.reset()
    q_cmd = plant.home_q.copy()
    q_cmd[0] += 1.0
    states = [plant.step(q_cmd) for _ in range(100)]
    qd = np.array([s.qd for s in states])
    assert np.abs(qd).max() <= math.pi * 1.02
    # At 180 deg/s, 1 rad takes 0.32 s plus the servo lag: not there at 0.2 s.
    assert abs(states[99].q[0] - q_cmd[0]) > 0.3
    # The other joints follow the joint-space line and barely move.
    assert np.abs(states[99].q[1:] - plant.home_q[1:]).max() < 1e-3


def test_ik_puts_the_tip_at_a_point_through_the_trocar(plant):
    plant.reset()
    target = np.array([0.012, -0.008, 0.004])
    s = _go(plant, target)[-1]
    assert np.linalg.norm(s.tip_position - target) < 2e-5
    assert s.rcm_error < 2e-5
    shaft = quat_matrix(s.tip_orientation)[:, 2]
    assert np.allclose(
        shaft, (target - plant.trocar) / np.linalg.norm(target - plant.trocar), atol=1e-4
    )
    # The state's RCM error is the helper's distance to the shaft line.
    start = s.tip_position - plant.shaft_length * shaft
    assert s.rcm_error == pytest.approx(rcm_error(plant.trocar, start, s.tip_position), abs=1e-9)
    assert plant.rcm_error(s) == pytest.approx(s.rcm_error, abs=1e-9)


def test_contact_force_is_the_model_force_seen_through_the_sensor():
    config = PlantConfig(seed=2, sensor=SensorSpec(bias_drift_std=0.0, torque_bias_drift_std=0.0))
    with Plant("planar", config, ContactParams(inclusions=False, relaxation_enabled=False)) as p:
        target = np.array([0.012, 0.010, R - 1.5e-3])
        states = _go(p, target, duration=0.4, hold=0.6)[-200:]
        assert all(s.in_contact for s in states)
        depth = R - np.array([s.tip_position[2] for s in states])
        assert np.allclose(depth, 1.5e-3, atol=3e-5)
        model = np.array([p.contact.normal_force(d, 0.012, 0.010) for d in depth])
        true_fz = np.array([s.true_force[2] for s in states])
        assert np.allclose(true_fz, model, rtol=1e-2)
        # The measured wrench, turned back into the phantom frame, averages to the true force.
        measured = np.array([quat_matrix(s.tip_orientation) @ s.wrench[:3] for s in states])
        noise = 3 * 0.003 / math.sqrt(len(states))
        assert abs(measured[:, 2].mean() - true_fz.mean()) < noise
        assert np.abs(measured[:, :2].mean(axis=0)).max() < noise + 0.01 * true_fz.mean()
        assert np.std(measured[:, 2] - true_fz) == pytest.approx(0.003, rel=0.25)


def test_pressing_straight_down_gives_force_along_the_shaft_axis(plant):
    plant.reset()
    s = _go(plant, [0.0, 0.0, R - 1.0e-3])[-1]
    assert s.in_contact
    fx, fy, fz, tx, ty, tz = s.true_wrench
    # The tissue pushes the probe back up the shaft: along the sensor's -z.
    assert fz < -0.02
    assert abs(fx) < 1e-3 * abs(fz) and abs(fy) < 1e-3 * abs(fz)
    assert max(abs(tx), abs(ty), abs(tz)) < 1e-3 * abs(fz) * plant.shaft_length


def test_tilted_wrench_is_the_force_and_its_moment_in_the_sensor_frame(plant):
    plant.reset()
    s = _go(plant, [0.018, 0.0, R - 1.0e-3])[-1]
    assert s.in_contact
    rot = quat_matrix(s.tip_orientation)  # phantom frame == world orientation here (no yaw)
    f_sensor = rot.T @ s.true_force
    assert np.allclose(s.true_wrench[:3], f_sensor, atol=1e-12)
    assert f_sensor[0] != 0.0  # tilted by ~10 deg: a lateral component in the sensor frame
    # Moment about the sensor origin of the force at the contact point (ball bottom).
    normal = np.array(plant.contact.normal)
    lever = np.array([0.0, 0.0, plant.shaft_length]) - R * (rot.T @ normal)
    assert np.allclose(s.true_wrench[3:], np.cross(lever, f_sensor), atol=1e-12)


def test_the_arm_feels_the_tissue():
    # Without gravity the servos' torques at rest are exactly what holds the contact force.
    with Plant("planar", PlantConfig(gravity=0.0), NO_TABLE) as p:
        s = _go(p, [0.008, 0.004, R - 1.5e-3], hold=0.3)[-1]
        torques = np.array([j[3] for j in p.client.getJointStates(p.robot, p.joint_indices)])
        jac = p.kinematics.fk_jacobian(s.q).jacobian
        expected = -jac[:3].T @ s.true_force  # world == phantom orientation here
        assert np.abs(expected).max() > 1e-3
        assert np.allclose(torques, expected, atol=0.05 * np.abs(expected).max())


def _run(plant: Plant, n_sweep: int = 150) -> list[PlantState]:
    states = [plant.reset()]
    states += _go(plant, [0.004, 0.0, R - 1.0e-3], duration=0.2, hold=0.05)
    q = plant.state.q
    for k in range(n_sweep):
        if k % 5 == 0:
            q = plant.ik([0.004 - 0.01 * k / n_sweep, 0.002 * k / n_sweep, R - 1.0e-3], q0=q)
        states.append(plant.step(q))
    return states


def _same(a: PlantState, b: PlantState) -> bool:
    return all(
        np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True)
        for f in (
            "q",
            "qd",
            "tip_position",
            "tip_orientation",
            "tip_velocity",
            "wrench",
            "true_wrench",
            "true_force",
        )
    ) and (a.t, a.in_contact, a.rcm_error) == (b.t, b.in_contact, b.rcm_error)


def test_two_plants_with_the_same_seed_are_bit_identical():
    spec = SensorSpec(spike_rate=5.0, dropout_rate=2.0)
    config = PlantConfig(seed=5, sensor=spec)
    with Plant("planar", config) as a, Plant("planar", config) as b:
        ra, rb = _run(a), _run(b)
        assert sum(s.in_contact for s in ra) > 100
        assert all(_same(x, y) for x, y in zip(ra, rb, strict=True))
        # A reset plant repeats its own run.
        assert all(_same(x, y) for x, y in zip(_run(a), ra, strict=True))
    with Plant("planar", PlantConfig(seed=6, sensor=spec), NO_TABLE) as c:
        rc = _run(c, n_sweep=10)
        assert not np.allclose(rc[-1].wrench, ra[len(rc) - 1].wrench, equal_nan=True)


def test_shaft_length_moves_the_tip_along_the_shaft():
    with Plant("planar", PlantConfig(shaft_length=0.25), NO_TABLE) as short:
        q = short.home_q
        with Plant("planar", PlantConfig(shaft_length=0.35), NO_TABLE) as long_:
            a, b = short.fk(q), long_.fk(q)
            assert np.allclose(b[:3, 3] - a[:3, 3], 0.10 * a[:3, 2], atol=1e-12)
            # Each plant's own home still puts the ball at the same point above the surface.
            assert np.allclose(short.state.tip_position, long_.state.tip_position, atol=1e-6)
            flange = long_.kinematics.fk(long_.home_q, link="flange")
            tip = long_.kinematics.fk(long_.home_q)
            assert np.linalg.norm(tip[:3, 3] - flange[:3, 3]) == pytest.approx(SENSOR_OFFSET + 0.35)


def test_phantom_pose_and_frames():
    config = PlantConfig(phantom_position=(-0.45, -0.20, 0.03), phantom_yaw=0.7)
    with Plant("planar", config, NO_TABLE) as p:
        target = np.array([0.010, 0.005, 0.004])
        s = _go(p, target)[-1]
        assert np.linalg.norm(s.tip_position - target) < 2e-5
        # Orientation in the phantom frame: the shaft points from the trocar to the tip.
        d = target - p.trocar
        assert np.allclose(quat_matrix(s.tip_orientation)[:, 2], d / np.linalg.norm(d), atol=1e-4)
        assert np.allclose(p.to_phantom(p.to_world(target)), target, atol=1e-15)
        assert np.allclose(p.to_world([0, 0, 0]), [-0.45, -0.20, 0.03])


@pytest.mark.parametrize(
    "q_cmd",
    [np.zeros(5), np.zeros((2, 6)), [0, 0, math.nan, 0, 0, 0], [0, 0, 0, 0, 0, 7.0], "home"],
)
def test_bad_joint_command_raises(plant, q_cmd):
    plant.reset()
    with pytest.raises(ValueError, match="q_cmd"):
        plant.step(q_cmd)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"dt": 0.0}, "dt"),
        ({"dt": 0.05}, "dt"),
        ({"trocar": (0.0, 0.0)}, "trocar"),
        ({"trocar": (0.0, math.nan, 0.1)}, "trocar"),
        ({"shaft_length": 2.0}, "shaft_length"),
        ({"phantom_position": (1.0, 2.0)}, "phantom_position"),
        ({"position_gain": 0.0}, "position_gain"),
        ({"seed": 1.5}, "seed"),
        ({"sensor": {"noise_std": -1.0}}, "sensor.noise_std"),
    ],
)
def test_bad_config_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        PlantConfig(**kwargs)


def test_other_bad_input_raises(plant):
    with pytest.raises(ValueError, match="q0"):
        plant.reset(q0=[0.0] * 5)
    with pytest.raises(ValueError, match="trocar"):
        plant.ik(plant.trocar)
    with pytest.raises(ValueError, match="tip_position"):
        plant.ik([0.0, 0.0])
    with pytest.raises(ValueError, match="config"):
        Plant("planar", config={"dt": 0.002})
    with pytest.raises(ValueError, match="trocar"):
        Plant("planar", PlantConfig(trocar=(0.0, 0.0, 0.002)), NO_TABLE)
    plant.reset()
