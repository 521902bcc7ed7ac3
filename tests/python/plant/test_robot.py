"""UR5e URDF, tool generation, the KDL kinematics and IK built from it, and the RCM helper."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pybullet
import pytest
from pybullet_utils.bullet_client import BulletClient

from rmis.plant.robot import (
    BALL_RADIUS,
    JOINT_NAMES,
    SENSOR_OFFSET,
    arm_urdf_path,
    axis_angle_pose,
    bullet_link_poses,
    kinematics_from_urdf,
    load_chain,
    pose_matrix,
    quat_matrix,
    rcm_error,
    tool_urdf,
    tool_urdf_path,
    ur5e_dir,
)

# Universal Robots' published UR5e DH table, typed in again here so the test does not read it
# from the code under test.
DH_D = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
DH_A = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
DH_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)


def dh_fk(q) -> np.ndarray:
    """Classic DH product T = prod Rz(theta) Tz(d) Tx(a) Rx(alpha): base to flange."""
    t = np.eye(4)
    for theta, d, a, alpha in zip(q, DH_D, DH_A, DH_ALPHA, strict=True):
        ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
        t = t @ np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0.0, sa, ca, d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    return t


@pytest.fixture(scope="module")
def bullet():
    client = BulletClient(connection_mode=pybullet.DIRECT)
    yield client
    client.disconnect()


def _load(client, path):
    return client.loadURDF(str(path), useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE)


def test_pose_matrix_matches_pybullet_and_identity():
    assert np.array_equal(pose_matrix([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]), np.eye(4))
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        p = rng.uniform(-1.0, 1.0, 3)
        t = pose_matrix(p, q)
        want = np.array(pybullet.getMatrixFromQuaternion(q.tolist())).reshape(3, 3)
        assert np.allclose(t[:3, :3], want, atol=1e-15, rtol=0)
        assert np.array_equal(quat_matrix(q), t[:3, :3])
        assert np.array_equal(t[:3, 3], p) and np.array_equal(t[3], [0.0, 0.0, 0.0, 1.0])
        assert np.allclose(t[:3, :3] @ t[:3, :3].T, np.eye(3), atol=1e-15)


def test_axis_angle_pose_turns_about_the_normalised_axis():
    assert np.allclose(
        axis_angle_pose([0, 0, 2.0], math.pi / 2)[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    )
    rng = np.random.default_rng(6)
    for _ in range(10):
        axis, angle = rng.normal(size=3), rng.uniform(-math.pi, math.pi)
        t = axis_angle_pose(axis, angle)
        # Against the rotation of the axis-angle quaternion (sin(a/2) axis, cos(a/2)).
        half = 0.5 * angle
        quat = [*(math.sin(half) * axis / np.linalg.norm(axis)), math.cos(half)]
        want = np.array(pybullet.getMatrixFromQuaternion(quat)).reshape(3, 3)
        assert np.allclose(t[:3, :3], want, atol=1e-14, rtol=0)
        assert np.array_equal(t[:3, 3], np.zeros(3))


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: pose_matrix([0.0, 0.0], [0.0, 0.0, 0.0, 1.0]), "position"),
        (lambda: pose_matrix([0.0, np.nan, 0.0], [0.0, 0.0, 0.0, 1.0]), "position"),
        (lambda: pose_matrix([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]), "quat_xyzw"),
        (lambda: pose_matrix([0.0, 0.0, 0.0], [0.0, 0.0, np.inf, 1.0]), "quat_xyzw"),
        (lambda: pose_matrix([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 2.0]), "quat_xyzw"),
        (lambda: quat_matrix("wxyz"), "quat_xyzw"),
        (lambda: axis_angle_pose([0.0, 0.0, 0.0], 1.0), "axis"),
        (lambda: axis_angle_pose([0.0, 1.0], 1.0), "axis"),
        (lambda: axis_angle_pose([0.0, 0.0, 1.0], np.nan), "angle"),
    ],
)
def test_pose_helpers_name_the_bad_argument(call, name):
    with pytest.raises(ValueError, match=name):
        call()


def test_pybullet_model_of_the_urdf_matches_published_dh(bullet):
    body = _load(bullet, arm_urdf_path())
    rng = np.random.default_rng(0)
    worst_model = worst_state = 0.0
    for _ in range(100):
        q = rng.uniform(-2 * math.pi, 2 * math.pi, 6)
        want = dh_fk(q)
        got = bullet_link_poses(bullet, body, q)["flange"]
        worst_model = max(worst_model, float(np.abs(got[:3, 3] - want[:3, 3]).max()))
        assert np.allclose(got[:3, :3], want[:3, :3], atol=1e-12, rtol=0)
        # PyBullet's simulated state after a reset, read back through getLinkState.
        for j, v in enumerate(q):
            bullet.resetJointState(body, j, v)
        state = bullet.getLinkState(body, 6, computeForwardKinematics=1)
        worst_state = max(worst_state, float(np.abs(np.array(state[4]) - want[:3, 3]).max()))
    assert worst_model <= 1e-9
    # getLinkState passes poses through single precision (~1e-7 relative) on the way out.
    assert worst_state <= 1e-6


def test_kdl_chain_from_urdf_matches_published_dh():
    chain = kinematics_from_urdf(arm_urdf_path())
    assert tuple(chain.joint_names) == JOINT_NAMES
    rng = np.random.default_rng(1)
    for _ in range(100):
        q = rng.uniform(-2 * math.pi, 2 * math.pi, 6)
        assert np.abs(chain.fk(q) - dh_fk(q)).max() <= 1e-12


def test_urdf_joint_limits_and_masses_are_the_published_ones():
    chain = kinematics_from_urdf(arm_urdf_path())
    assert np.allclose(chain.lower, -2 * math.pi) and np.allclose(chain.upper, 2 * math.pi)
    assert np.allclose(chain.velocity_limit, math.pi)
    effort = [j.effort for j in load_chain(arm_urdf_path()) if j.movable]
    assert effort == [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
    import xml.etree.ElementTree as ET

    root = ET.parse(arm_urdf_path()).getroot()
    mass = {
        link.get("name"): float(link.find("inertial/mass").get("value"))
        for link in root.findall("link")
    }
    moving = ["shoulder_link", "upper_arm_link", "forearm_link"]
    moving += ["wrist_1_link", "wrist_2_link", "wrist_3_link"]
    assert [mass[n] for n in moving] == [3.761, 8.058, 2.846, 1.37, 1.3, 0.365]
    # A link without mass data would get PyBullet's 1 kg default: every link declares one.
    assert all(link.find("inertial") is not None for link in root.findall("link"))


def test_pybullet_loads_urdf_masses_and_limits(bullet):
    body = _load(bullet, tool_urdf_path(0.3))
    for j, name in enumerate(JOINT_NAMES):
        info = bullet.getJointInfo(body, j)
        assert info[1].decode() == name
        assert info[8] == pytest.approx(-2 * math.pi) and info[9] == pytest.approx(2 * math.pi)
        assert info[10] == (150.0 if j < 3 else 28.0)
    assert bullet.getDynamicsInfo(body, 1)[0] == pytest.approx(8.058)


REPO_UR5E = Path(__file__).resolve().parents[3] / "third_party" / "ur5e"


def test_shipped_urdf_is_the_generator_output():
    spec = importlib.util.spec_from_file_location("make_urdf", REPO_UR5E / "make_urdf.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.urdf() == (REPO_UR5E / "ur5e.urdf").read_text()
    # What the code loads is that same file (or an installed copy of it).
    assert arm_urdf_path().read_text() == module.urdf()


def test_tool_urdf_keeps_arm_and_places_tip_at_shaft_length():
    arm = arm_urdf_path().read_text()
    q = np.array([0.3, -1.2, 1.5, -1.9, -1.4, 0.7])
    flange = kinematics_from_urdf(arm_urdf_path()).fk(q)
    for length in (0.2, 0.3, 0.45):
        text = tool_urdf(length)
        assert text.startswith(arm[: arm.rindex("</robot>")])
        tip = kinematics_from_urdf(text, tip="tip").fk(q)
        # The tip frame keeps the flange's orientation and sits along its z.
        assert np.allclose(tip[:3, :3], flange[:3, :3], atol=1e-12)
        offset = flange[:3, :3].T @ (tip[:3, 3] - flange[:3, 3])
        assert np.allclose(offset, [0.0, 0.0, SENSOR_OFFSET + length], atol=1e-12)


def test_tool_length_moves_pybullet_tip(bullet):
    q = [0.2, -1.4, 1.7, -1.8, -1.5, 0.1]
    tips = {}
    for length in (0.25, 0.35):
        body = _load(bullet, tool_urdf_path(length))
        for j, v in enumerate(q):
            bullet.resetJointState(body, j, v)
        n = bullet.getNumJoints(body)
        assert bullet.getJointInfo(body, n - 1)[12] == b"tip"
        state = bullet.getLinkState(body, n - 1, computeForwardKinematics=1)
        tips[length] = (np.array(state[4]), quat_matrix(state[5])[:, 2])
        assert bullet.getVisualShapeData(body)[-1][3][0] == pytest.approx(BALL_RADIUS)
    (p1, z1), (p2, _) = tips[0.25], tips[0.35]
    assert np.allclose(p2 - p1, 0.10 * z1, atol=1e-6)


def test_tool_urdf_path_is_cached_by_content(tmp_path):
    a = tool_urdf_path(0.3, cache_dir=tmp_path)
    b = tool_urdf_path(0.3, cache_dir=tmp_path)
    c = tool_urdf_path(0.31, cache_dir=tmp_path)
    assert a == b and a != c
    assert a.read_text() == tool_urdf(0.3)


@pytest.mark.parametrize("length", [0.0, -0.1, 1.0, float("nan"), "long"])
def test_bad_shaft_length_raises(length):
    with pytest.raises(ValueError, match="shaft_length"):
        tool_urdf(length)


def test_load_chain_errors():
    text = tool_urdf(0.3)
    with pytest.raises(ValueError, match=r"^tip: .*nowhere"):
        load_chain(text, tip="nowhere")
    with pytest.raises(ValueError, match=r"^base: no link"):
        load_chain(text, base="nowhere")
    chain = load_chain(text)
    assert chain[-1].child == "tip" and chain[0].parent == "base_link"
    assert [j.name for j in chain if j.movable] == list(JOINT_NAMES)


def test_jacobian_matches_finite_differences():
    chain = kinematics_from_urdf(tool_urdf(0.3), tip="tip")
    q = np.array([0.1, -1.3, 1.6, -1.9, -1.5, 0.4])
    fj = chain.fk_jacobian(q)
    t0, jac = fj.pose, fj.jacobian
    eps = 1e-7
    for k in range(6):
        dq = np.zeros(6)
        dq[k] = eps
        t1 = chain.fk(q + dq)
        assert np.allclose((t1[:3, 3] - t0[:3, 3]) / eps, jac[:3, k], atol=1e-6)
        # Angular part: the skew part of dR R^T.
        w = (t1[:3, :3] - t0[:3, :3]) @ t0[:3, :3].T / eps
        assert np.allclose([w[2, 1], w[0, 2], w[1, 0]], jac[3:, k], atol=1e-6)


def test_ik_reaches_position_and_axis():
    chain = kinematics_from_urdf(tool_urdf(0.3), tip="tip")
    seed = np.array([0.0, -1.5, 1.8, -1.86, -1.57, 0.0])
    start = chain.fk(seed)[:3, 3]
    rng = np.random.default_rng(3)
    for _ in range(10):
        target = start + rng.uniform(-0.05, 0.05, 3)
        axis = np.array([*rng.uniform(-0.3, 0.3, 2), -1.0])
        q = chain.ik(target, axis=axis, q0=seed)
        t = chain.fk(q)
        assert np.linalg.norm(t[:3, 3] - target) < 1e-9
        assert np.allclose(t[:3, 2], axis / np.linalg.norm(axis), atol=1e-9)


def test_ik_out_of_reach_and_bad_input_raise():
    chain = kinematics_from_urdf(tool_urdf(0.3), tip="tip")
    seed = np.array([0.0, -1.5, 1.8, -1.86, -1.57, 0.0])
    with pytest.raises(ValueError, match="not reached"):
        chain.ik([3.0, 0.0, 0.0], q0=seed)
    with pytest.raises(ValueError, match="position"):
        chain.ik([np.nan, 0.0, 0.0], q0=seed)
    with pytest.raises(ValueError, match="axis"):
        chain.ik([0.4, 0.0, 0.2], axis=[0.0, 0.0, 0.0], q0=seed)
    with pytest.raises(ValueError, match="q0"):
        chain.ik([0.4, 0.0, 0.2])
    with pytest.raises(ValueError, match="q: must have 6"):
        chain.fk(np.zeros(5))
    with pytest.raises(ValueError, match="finite"):
        chain.fk([0, 0, np.inf, 0, 0, 0])


def test_kdl_fk_equals_pybullet_on_the_fixture():
    # The committed fixture's PyBullet poses (tools/export_chain_fixture.py), within 1e-9.
    path = Path(__file__).resolve().parents[2] / "cpp" / "fixtures" / "ur5e_chain.txt"
    chain = kinematics_from_urdf(tool_urdf_path(), tip="tip")
    lines = path.read_text().splitlines()
    samples = [line.split()[1:] for line in lines if line.startswith("sample ")]
    assert len(samples) >= 100
    for values in samples:
        v = np.array([float(x) for x in values])
        t = chain.fk(v[:6])
        assert np.abs(t[:3, 3] - v[6:9]).max() <= 1e-9
        assert np.abs(t[:3, :3] - v[9:].reshape(3, 3)).max() <= 1e-9


def test_rcm_error_on_known_lines():
    # The line x = t along the x axis: the point (1, 2, 2) is sqrt(8) away.
    assert rcm_error([1.0, 2.0, 2.0], [0.0, 0.0, 0.0], [5.0, 0.0, 0.0]) == pytest.approx(
        math.sqrt(8.0)
    )
    # A point on the line (beyond the segment: the shaft line is infinite) is at zero.
    assert rcm_error([9.0, 9.0, 9.0], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]) == pytest.approx(0.0)
    with pytest.raises(ValueError, match="differ"):
        rcm_error([0, 0, 1], [1, 1, 1], [1, 1, 1])
    with pytest.raises(ValueError, match="point"):
        rcm_error([0, 0], [0, 0, 0], [1, 1, 1])


def test_ur5e_dir_holds_the_shipped_description(tmp_path, monkeypatch):
    folder = ur5e_dir()
    assert (folder / "ur5e.urdf").is_file() and (folder / "tool.urdf.in").is_file()
    assert (REPO_UR5E / "README.md").is_file()
    # $RMIS_UR5E_DIR wins when it holds the description.
    for name in ("ur5e.urdf", "tool.urdf.in"):
        (tmp_path / name).write_text((folder / name).read_text())
    monkeypatch.setenv("RMIS_UR5E_DIR", str(tmp_path))
    assert ur5e_dir() == tmp_path
