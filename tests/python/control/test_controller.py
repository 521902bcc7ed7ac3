"""The controller's Python API: KDL kinematics against PyBullet, construction, bad input."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
from pathlib import Path

import numpy as np
import pybullet
import pytest
from pybullet_utils.bullet_client import BulletClient

from rmis import _core
from rmis.control import (
    ControllerParams,
    ControllerState,
    RcmImpedanceController,
    check_trocar,
    controller_for,
)
from rmis.plant.contact import ContactParams
from rmis.plant.phantom import load_phantom
from rmis.plant.plant import Plant, PlantConfig
from rmis.plant.robot import bullet_link_poses, kinematics_from_urdf, load_chain, tool_urdf_path

ROOT = Path(__file__).resolve().parents[3]


def _exporter():
    """tools/export_chain_fixture.py: its PyBullet-model FK is the reference for the fixture."""
    spec = importlib.util.spec_from_file_location(
        "export_chain_fixture", ROOT / "tools" / "export_chain_fixture.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def plant():
    with Plant("planar", PlantConfig(seed=0), ContactParams(inclusions=False)) as p:
        yield p


def test_kdl_fk_equals_pybullet_live_for_random_configurations():
    urdf = tool_urdf_path()
    ctrl = RcmImpedanceController(kinematics_from_urdf(urdf, tip="tip"), trocar=(0.0, 0.0, 1.0))
    client = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        body = client.loadURDF(
            str(urdf), useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE
        )
        tip_index = next(
            j
            for j in range(client.getNumJoints(body))
            if client.getJointInfo(body, j)[12] == b"tip"
        )
        rng = np.random.default_rng(7)
        worst_p = worst_r = worst_state = 0.0
        for _ in range(100):
            q = rng.uniform(-2 * math.pi, 2 * math.pi, 6)
            want = bullet_link_poses(client, body, q)["tip"]
            got = ctrl.kinematics.fk(q)
            worst_p = max(worst_p, float(np.abs(got[:3, 3] - want[:3, 3]).max()))
            d = got[:3, :3].T @ want[:3, :3]
            # atan2 of the skew and symmetric parts: exact for tiny angles, unlike acos.
            skew = np.array([d[2, 1] - d[1, 2], d[0, 2] - d[2, 0], d[1, 0] - d[0, 1]]) / 2.0
            angle = math.atan2(float(np.linalg.norm(skew)), (np.trace(d) - 1.0) / 2.0)
            worst_r = max(worst_r, angle)
            # The simulated state, read back through single-precision getLinkState.
            for k, v in enumerate(q):
                client.resetJointState(body, k, v)
            state = client.getLinkState(body, tip_index, computeForwardKinematics=1)
            worst_state = max(worst_state, float(np.abs(np.array(state[4]) - got[:3, 3]).max()))
    finally:
        client.disconnect()
    assert worst_p <= 1e-9
    assert worst_r <= 1e-9
    assert worst_state <= 1e-6


def test_committed_fixture_is_what_the_exporter_writes_now(tmp_path):
    # The gtests read tests/cpp/fixtures/ur5e_chain.txt; a URDF change must regenerate it.
    out = _exporter().export(tmp_path / "chain.txt")
    committed = (ROOT / "tests" / "cpp" / "fixtures" / "ur5e_chain.txt").read_text()
    assert out.read_text() == committed


def test_controller_for_uses_the_plants_kinematics_frame_and_trocar(plant):
    ctrl = controller_for(plant)
    assert ctrl.joint_names == tuple(j.name for j in load_chain(plant.urdf_path) if j.movable)
    assert np.allclose(ctrl.trocar, plant.trocar)
    assert ctrl.dt == plant.dt
    q = plant.home_q
    assert np.allclose(ctrl.fk(q), plant.fk(q), atol=1e-12)
    # Defaults are critically damped and the insertion limit keeps the sensor out of the port.
    assert np.allclose(ctrl.damping, 2 * np.sqrt(400.0 * 1.0))
    assert ctrl.params.max_insertion == pytest.approx(plant.shaft_length - 0.02)


def test_first_step_holds_the_home_pose_and_reports_state(plant):
    s = plant.reset()
    ctrl = controller_for(plant)
    assert ctrl.mode == "idle"
    q = ctrl.step(s.tip_position, np.zeros(6), s.q)
    st = ctrl.state
    assert isinstance(st, ControllerState)
    assert st.mode == "tracking" and st.fault == "none" and st.fault_reason == ""
    assert np.abs(q - s.q).max() < 1e-6
    assert st.rcm_error < 1e-9 and st.rcm_error_command < 1e-9
    assert st.insertion == pytest.approx(np.linalg.norm(plant.trocar - s.tip_position), abs=1e-6)
    with pytest.raises(dataclasses.FrozenInstanceError):
        st.mode = "fault"


def test_task_frame_positions_round_trip_through_the_base_frame(plant):
    s = plant.reset()
    ctrl = controller_for(plant)
    target = s.tip_position + np.array([0.002, -0.001, -0.001])
    q = s.q
    for _ in range(200):  # perfect servo: the command is the next measurement
        q = ctrl.step(target, np.zeros(6), q)
    assert np.allclose(ctrl.state.tip_command, target, atol=1e-12)
    assert np.allclose(ctrl.fk(q)[:3, 3], target, atol=1e-9)


@pytest.mark.parametrize(
    ("args", "name"),
    [
        (((math.nan, 0.0, 0.0), np.zeros(6), None), "x_desired"),
        (((0.0, 0.0), np.zeros(6), None), "x_desired"),
        ((np.zeros((3, 1)), np.zeros(6), None), "x_desired"),
        (((0.0, 0.0, 0.0), np.zeros(5), None), "wrench_measured"),
        (((0.0, 0.0, 0.0), np.zeros(6), np.zeros(7)), "q_measured"),
        ((("a", "b", "c"), np.zeros(6), None), "x_desired"),
        (((0.0, 0.0, 0.0), None, None), "wrench_measured"),
    ],
)
def test_bad_step_input_raises_value_error_naming_the_argument(plant, args, name):
    s = plant.reset()
    ctrl = controller_for(plant)
    x, w, q = args
    with pytest.raises(ValueError, match=rf"^{name}"):
        ctrl.step(x, w, s.q if q is None else q)
    with pytest.raises(ValueError, match=r"^roll"):
        ctrl.step(s.tip_position, np.zeros(6), s.q, roll=math.inf)
    assert ctrl.mode == "idle"  # nothing happened


def test_trocar_inside_the_tissue_is_rejected(plant):
    with pytest.raises(ValueError, match=r"^trocar: .* inside the tissue"):
        controller_for(plant, trocar=(0.0, 0.0, -0.004))
    with pytest.raises(ValueError, match=r"^trocar: .* inside the tissue"):
        check_trocar(load_phantom("planar"), (0.005, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"^trocar"):
        controller_for(plant, trocar=(0.0, math.nan, 0.1))


@pytest.mark.parametrize(
    ("kw", "name"),
    [
        ({"mass": (1.0, 0.0, 1.0)}, "mass[1]"),
        ({"stiffness": (400.0, 400.0, 0.0)}, "damping[2]"),  # K = 0 needs an explicit damping
        ({"force_limit": -1.0}, "force_limit"),
        ({"rcm_limit": 0.0}, "rcm_limit"),
        ({"release_fraction": 1.5}, "release_fraction"),
        ({"max_insertion": 0.001}, "max_insertion"),
    ],
)
def test_bad_parameter_values_are_named(plant, kw, name):
    with pytest.raises(ValueError, match=rf"^{re_escape(name)}"):
        controller_for(plant, params=ControllerParams(**kw))


def test_bad_parameter_shapes_are_named():
    with pytest.raises(ValueError, match=r"^stiffness"):
        ControllerParams(stiffness=(1.0, 2.0))
    with pytest.raises(ValueError, match=r"^force_reference"):
        ControllerParams(force_reference=(0.0, 0.0, math.inf))
    with pytest.raises(ValueError, match=r"^force_limit"):
        ControllerParams(force_limit="2 N")
    p = ControllerParams(damping=(None, 30.0, None), mass=2.0)
    assert p.mass == (2.0, 2.0, 2.0) and math.isnan(p.damping[0]) and p.damping[1] == 30.0


def test_light_contact_regulates_force_along_z():
    p = ControllerParams.light_contact(0.25)
    assert p.stiffness[2] == 0.0 and p.force_reference == (0.0, 0.0, 0.25)
    assert p.stiffness[:2] == (400.0, 400.0) and p.damping[2] > 0


def test_params_defaults_and_fields_are_the_cpp_structs():
    core = _core.control.ControllerParams()
    p = ControllerParams()
    for name in core.FIELDS:
        if name in ("dt", "trocar", "task_rotation", "admittance", "max_insertion"):
            continue
        assert np.array_equal(np.asarray(getattr(p, name)), np.asarray(getattr(core, name))), name
    assert p.mass == tuple(core.admittance.mass) and p.stiffness == tuple(core.admittance.stiffness)
    with pytest.raises(ValueError, match=r"^force_limit"):
        bad = p.to_core(0.002, np.zeros(3), np.eye(3))
        bad.force_limit = -1.0
        bad.validate()
    assert repr(_core.control.Mode.tracking) == "<Mode.tracking: 1>"


def re_escape(s: str) -> str:
    import re

    return re.escape(s)


def test_core_structs_repr_their_fields(plant):
    params = repr(_core.control.ControllerParams())
    assert params.startswith("ControllerParams(") and "force_limit=" in params
    assert "admittance=AdmittanceParams(mass=array(shape=(3,)" in params
    ik = repr(_core.control.IkOptions())
    assert ik.startswith("IkOptions(tolerance=") and "max_iterations=" in ik
    s = plant.reset()
    ctrl = controller_for(plant)
    ctrl.step(s.tip_position, np.zeros(6), s.q)
    state = repr(ctrl.base_state)
    assert state.startswith("ControllerState(mode=Mode.tracking, fault=Fault.none")
    assert "q_command=array(shape=(" in state
