"""The UR5e with its palpation tool: URDF, kinematic chain, forward kinematics and a small IK.

``third_party/ur5e/ur5e.urdf`` is the single source of truth for the arm's kinematics: the plant
loads it into PyBullet, :func:`load_chain` parses it for the numpy kinematics below, and the C++
KDL controller reads the same file. The tool (force/torque sensor, shaft, 2 mm ball) is appended
from ``tool.urdf.in`` with the shaft length substituted, so the arm part stays byte-for-byte the
shipped file whatever the tool.

Frames: ``base_link`` is the robot base (z up); ``flange`` is DH frame 6; ``ft_sensor`` is the
sensor's measurement frame, 14.5 mm beyond the flange; ``tip`` is the centre of the ball, the
shaft length beyond the sensor face. All tool frames share the flange's orientation, z along the
shaft pointing away from the robot.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from string import Template

import numpy as np

__all__ = [
    "BALL_RADIUS",
    "DEFAULT_SHAFT_LENGTH",
    "JOINT_NAMES",
    "SENSOR_OFFSET",
    "SHAFT_RADIUS",
    "Chain",
    "Joint",
    "arm_urdf_path",
    "axis_angle_pose",
    "bullet_link_poses",
    "ik",
    "load_chain",
    "pose_matrix",
    "quat_matrix",
    "rcm_error",
    "tool_urdf",
    "tool_urdf_path",
    "ur5e_dir",
]

BALL_RADIUS = 1.0e-3  # 2 mm diameter probe (seed paper)
SHAFT_RADIUS = 0.8e-3  # thinner than the ball, so only the ball can touch the tissue
DEFAULT_SHAFT_LENGTH = 0.30
SENSOR_OFFSET = 0.0145  # flange to the sensor's measurement frame (Nano17 height)
_STEEL_DENSITY = 7850.0  # kg/m^3
JOINT_NAMES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)


def ur5e_dir() -> Path:
    """The folder with ``ur5e.urdf`` and ``tool.urdf.in``.

    An installed wheel carries them beside this module (``rmis/plant/ur5e``); a source checkout
    has them in ``third_party/ur5e``. ``$RMIS_UR5E_DIR`` overrides both.
    """
    env = os.environ.get("RMIS_UR5E_DIR", "").strip()
    candidates = [Path(env)] if env else []
    here = Path(__file__).resolve()
    candidates += [here.parent / "ur5e", here.parents[3] / "third_party" / "ur5e"]
    for c in candidates:
        if (c / "ur5e.urdf").is_file() and (c / "tool.urdf.in").is_file():
            return c
    raise FileNotFoundError(
        "the UR5e description (ur5e.urdf, tool.urdf.in) was not found in "
        + ", ".join(str(c) for c in candidates)
    )


def arm_urdf_path() -> Path:
    """The shipped arm URDF (base_link to flange)."""
    return ur5e_dir() / "ur5e.urdf"


def _check_shaft_length(shaft_length: float) -> float:
    try:
        length = float(shaft_length)
    except (TypeError, ValueError):
        raise ValueError(f"shaft_length must be a number, got {shaft_length!r}") from None
    # The shaft must reach through a trocar to the tissue, yet not exceed the arm's own scale.
    if not (0.05 <= length <= 0.6):
        raise ValueError(f"shaft_length must be in [0.05, 0.6] m, got {shaft_length!r}")
    return length


def tool_urdf(shaft_length: float = DEFAULT_SHAFT_LENGTH, ball_radius: float = BALL_RADIUS) -> str:
    """The arm URDF with the palpation tool appended, as text."""
    length = _check_shaft_length(shaft_length)
    try:
        radius = float(ball_radius)
    except (TypeError, ValueError):
        raise ValueError(f"ball_radius must be a number, got {ball_radius!r}") from None
    if not (SHAFT_RADIUS < radius <= 0.01):
        raise ValueError(
            f"ball_radius must be in ({SHAFT_RADIUS}, 0.01] m (wider than the shaft), got {radius}"
        )
    folder = ur5e_dir()
    arm = (folder / "ur5e.urdf").read_text()
    template = Template((folder / "tool.urdf.in").read_text())
    shaft_mass = _STEEL_DENSITY * math.pi * SHAFT_RADIUS**2 * length
    ball_mass = _STEEL_DENSITY * 4.0 / 3.0 * math.pi * radius**3
    tool = template.substitute(
        shaft_length=repr(length),
        shaft_half=repr(length / 2.0),
        shaft_radius=repr(SHAFT_RADIUS),
        shaft_mass=f"{shaft_mass:.6g}",
        shaft_ixx=f"{shaft_mass * (3 * SHAFT_RADIUS**2 + length**2) / 12.0:.6g}",
        shaft_izz=f"{0.5 * shaft_mass * SHAFT_RADIUS**2:.6g}",
        ball_radius=repr(radius),
        ball_mass=f"{ball_mass:.6g}",
        ball_i=f"{0.4 * ball_mass * radius**2:.6g}",
    )
    end = arm.rindex("</robot>")
    return arm[:end] + tool + arm[end:]


def tool_urdf_path(
    shaft_length: float = DEFAULT_SHAFT_LENGTH, ball_radius: float = BALL_RADIUS, cache_dir=None
) -> Path:
    """Write :func:`tool_urdf` to a cache file (PyBullet loads files) and return its path.

    The file name carries a hash of the content, so concurrent plants and processes share one file
    per shaft length and an edited URDF never reuses a stale one.
    """
    text = tool_urdf(shaft_length, ball_radius)
    digest = hashlib.sha1(text.encode()).hexdigest()[:16]
    folder = Path(cache_dir) if cache_dir is not None else Path(tempfile.gettempdir()) / "rmis-urdf"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"ur5e_tool_{digest}.urdf"
    if not path.is_file() or path.read_text() != text:
        # Write then rename: another process may be loading the same path right now.
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".urdf.tmp")
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    return path


@dataclass(frozen=True)
class Joint:
    """One URDF joint: the fixed origin (parent link frame to joint frame) and the axis."""

    name: str
    type: str  # "revolute", "continuous", "prismatic" or "fixed"
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float = -math.inf
    upper: float = math.inf
    velocity: float = math.inf
    effort: float = math.inf

    @property
    def movable(self) -> bool:
        return self.type != "fixed"


def _floats(text: str | None, default: tuple[float, ...], what: str) -> tuple[float, ...]:
    if text is None:
        return default
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        raise ValueError(f"{what}: cannot parse {text!r} as numbers") from None
    if len(values) != len(default):
        raise ValueError(f"{what}: expected {len(default)} numbers, got {text!r}")
    return values


def load_chain(urdf, base: str = "base_link", tip: str | None = None) -> list[Joint]:
    """The joints from ``base`` to ``tip`` (default: follow the single branch to its end).

    ``urdf`` is a path or the URDF text. This small parser is what the numpy kinematics and the
    controller's KDL chain are both built from, so they cannot disagree with PyBullet's model.
    """
    text = str(urdf)
    if not text.lstrip().startswith("<"):
        text = Path(urdf).read_text()
    root = ET.fromstring(text)
    by_parent: dict[str, list[Joint]] = {}
    by_child: dict[str, Joint] = {}
    for el in root.findall("joint"):
        name = el.get("name", "?")
        jtype = el.get("type")
        if jtype not in ("revolute", "continuous", "prismatic", "fixed"):
            raise ValueError(f"joint {name}: unsupported type {jtype!r}")
        origin = el.find("origin")
        axis_el = el.find("axis")
        limit = el.find("limit")
        kw = {}
        if limit is not None and jtype != "continuous":
            for key in ("lower", "upper", "velocity", "effort"):
                if limit.get(key) is not None:
                    kw[key] = float(limit.get(key))
        elif limit is not None:
            for key in ("velocity", "effort"):
                if limit.get(key) is not None:
                    kw[key] = float(limit.get(key))
        axis = _floats(None if axis_el is None else axis_el.get("xyz"), (1.0, 0.0, 0.0), name)
        norm = math.sqrt(sum(a * a for a in axis))
        if jtype != "fixed" and norm == 0.0:
            raise ValueError(f"joint {name}: zero axis")
        joint = Joint(
            name=name,
            type=jtype,
            parent=el.find("parent").get("link"),
            child=el.find("child").get("link"),
            xyz=_floats(None if origin is None else origin.get("xyz"), (0.0, 0.0, 0.0), name),
            rpy=_floats(None if origin is None else origin.get("rpy"), (0.0, 0.0, 0.0), name),
            axis=tuple(a / norm for a in axis) if norm else axis,
            **kw,
        )
        by_parent.setdefault(joint.parent, []).append(joint)
        by_child[joint.child] = joint
    links = {el.get("name") for el in root.findall("link")}
    if base not in links:
        raise ValueError(f"base link {base!r} is not in the URDF")
    if tip is not None:
        if tip not in links:
            raise ValueError(f"tip link {tip!r} is not in the URDF")
        chain = []
        link = tip
        while link != base:
            if link not in by_child:
                raise ValueError(f"tip link {tip!r} does not descend from {base!r}")
            chain.append(by_child[link])
            link = by_child[link].parent
        return chain[::-1]
    chain = []
    link = base
    while link in by_parent:
        children = by_parent[link]
        if len(children) > 1:
            names = ", ".join(j.child for j in children)
            raise ValueError(f"link {link!r} branches ({names}): pass tip=")
        chain.append(children[0])
        link = children[0].child
    return chain


def rpy_matrix(rpy) -> np.ndarray:
    """URDF roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _finite_vector(value, name: str, n: int) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite ({n},) array, got {value!r}") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be a finite ({n},) array, got {value!r}")
    return v


def quat_matrix(quat_xyzw) -> np.ndarray:
    """(3, 3) rotation matrix of a unit quaternion in PyBullet's (x, y, z, w) order.

    The quaternion is not renormalised (so the matrix is the plain expression in its components,
    as ``pybullet.getMatrixFromQuaternion`` gives it); it must be a unit quaternion within 1e-6.
    Raises ``ValueError`` naming ``quat_xyzw`` on a wrong shape, non-finite or non-unit input.
    """
    q = _finite_vector(quat_xyzw, "quat_xyzw", 4)
    if abs(float(q @ q) - 1.0) > 2e-6:
        raise ValueError(f"quat_xyzw must be a unit quaternion, got {quat_xyzw!r}")
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def pose_matrix(position, quat_xyzw) -> np.ndarray:
    """(4, 4) homogeneous transform of a ``position`` (3,) and an xyzw unit quaternion (4,).

    The pose form PyBullet reports (``getLinkState``, ``getJointInfo``, ``getDynamicsInfo``);
    the rotation is :func:`quat_matrix`. Raises ``ValueError`` naming the bad argument.
    """
    p = _finite_vector(position, "position", 3)
    t = np.eye(4)
    t[:3, :3] = quat_matrix(quat_xyzw)
    t[:3, 3] = p
    return t


def axis_angle_pose(axis, angle: float) -> np.ndarray:
    """(4, 4) homogeneous rotation by ``angle`` (rad) about ``axis`` (normalised here), no offset.

    Rodrigues' form ``I + sin(angle) K + (1 - cos(angle)) K^2`` with ``K`` the cross-product
    matrix of the unit axis: a revolute joint turned by ``angle``, the way the PyBullet reference
    kinematics (tests, ``tools/export_chain_fixture.py``) compose it. :class:`Chain` uses an
    expanded form of the same rotation that agrees to rounding (~1e-16). Raises ``ValueError``
    naming ``axis`` (wrong shape, non-finite or zero) or ``angle`` (not a finite number).
    """
    a = _finite_vector(axis, "axis", 3)
    norm = np.linalg.norm(a)
    if norm == 0.0:
        raise ValueError(f"axis must be non-zero, got {axis!r}")
    try:
        theta = float(angle)
    except (TypeError, ValueError):
        raise ValueError(f"angle must be a finite number, got {angle!r}") from None
    if not math.isfinite(theta):
        raise ValueError(f"angle must be a finite number, got {angle!r}")
    a = a / norm
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    t = np.eye(4)
    t[:3, :3] = np.eye(3) + math.sin(theta) * k + (1 - math.cos(theta)) * k @ k
    return t


def bullet_link_poses(client, body: int, q) -> dict[str, np.ndarray]:
    """Link frames (4, 4) by child link name, composed from PyBullet's own double-precision joint
    model (``getJointInfo``, ``getDynamicsInfo``) at joint angles ``q`` (revolute joints in order):
    the independent reference the kinematics fixture and tests compare :class:`Chain` with.

    PyBullet gives each joint frame relative to the parent's inertial frame and reports its
    orientation inverted, hence the conjugate.
    """
    import pybullet

    frames = {-1: np.eye(4)}
    out = {}
    k = 0
    for j in range(client.getNumJoints(body)):
        info = client.getJointInfo(body, j)
        parent = info[16]
        dyn = client.getDynamicsInfo(body, parent)
        o = info[15]
        t = (
            frames[parent]
            @ pose_matrix(dyn[3], dyn[4])
            @ pose_matrix(info[14], (-o[0], -o[1], -o[2], o[3]))
        )
        if info[2] == pybullet.JOINT_REVOLUTE:
            t = t @ axis_angle_pose(info[13], q[k])
            k += 1
        frames[j] = t
        out[info[12].decode()] = t
    return out


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    t = 1.0 - c
    return np.array(
        [
            [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
            [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
            [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
        ]
    )


class Chain:
    """Numpy kinematics of a serial chain from :func:`load_chain` (revolute and fixed joints)."""

    def __init__(self, joints: list[Joint]):
        if not joints:
            raise ValueError("joints: the chain is empty")
        for j in joints:
            if j.type == "prismatic":
                raise ValueError(f"joint {j.name}: prismatic joints are not supported")
        self.joints = list(joints)
        self._origins = []
        for j in self.joints:
            t = np.eye(4)
            t[:3, :3] = rpy_matrix(j.rpy)
            t[:3, 3] = j.xyz
            self._origins.append(t)
        movable = [j for j in self.joints if j.movable]
        self.names = tuple(j.name for j in movable)
        self.n_dof = len(movable)
        self.lower = np.array([j.lower for j in movable])
        self.upper = np.array([j.upper for j in movable])
        self.velocity = np.array([j.velocity for j in movable])
        self.effort = np.array([j.effort for j in movable])
        self.tip_link = self.joints[-1].child

    @classmethod
    def from_urdf(cls, urdf, base: str = "base_link", tip: str | None = None) -> Chain:
        return cls(load_chain(urdf, base=base, tip=tip))

    def _q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (self.n_dof,):
            raise ValueError(f"q must have shape ({self.n_dof},), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError("q must be finite")
        return q

    def _walk(self, q: np.ndarray):
        """Yield (joint, transform before its rotation, transform after) along the chain."""
        t = np.eye(4)
        k = 0
        for j, origin in zip(self.joints, self._origins, strict=True):
            pre = t @ origin
            if j.movable:
                rot = np.eye(4)
                rot[:3, :3] = _axis_angle(np.asarray(j.axis), q[k])
                t = pre @ rot
                k += 1
            else:
                t = pre
            yield j, pre, t

    def fk(self, q, link: str | None = None) -> np.ndarray:
        """4x4 pose of ``link`` (default the chain's last link) in the base frame."""
        q = self._q(q)
        target = self.tip_link if link is None else link
        for j, _, t in self._walk(q):
            if j.child == target:
                return t
        raise ValueError(f"link {link!r} is not in the chain")

    def jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(pose of the last link, 6 x n geometric Jacobian [v; w] of its origin, base frame)."""
        q = self._q(q)
        axes, points = [], []
        t = np.eye(4)
        for j, pre, after in self._walk(q):
            t = after
            if j.movable:
                axes.append(pre[:3, :3] @ np.asarray(j.axis))
                points.append(pre[:3, 3])
        p = t[:3, 3]
        jac = np.empty((6, self.n_dof))
        for k, (a, o) in enumerate(zip(axes, points, strict=True)):
            jac[:3, k] = np.cross(a, p - o)
            jac[3:, k] = a
        return t, jac


def ik(
    chain: Chain,
    position,
    axis=None,
    q0=None,
    *,
    tol: float = 1e-10,
    max_iter: int = 300,
    damping: float = 1e-3,
) -> np.ndarray:
    """Joint angles that put the chain's last frame at ``position`` (base frame, m).

    With ``axis`` (a direction), the frame's z axis is also aligned with it; the roll about z is
    left free and stays near ``q0``'s. Damped least squares from ``q0`` (required: the UR has up
    to eight solutions and the caller picks the branch). Raises ``ValueError`` when the target is
    not reached to ``tol`` (out of reach, or a singular start).
    """
    target = np.asarray(position, dtype=np.float64)
    if target.shape != (3,) or not np.all(np.isfinite(target)):
        raise ValueError(f"position must be a finite (3,) array, got {position!r}")
    z_target = None
    if axis is not None:
        z_target = np.asarray(axis, dtype=np.float64)
        norm = np.linalg.norm(z_target) if z_target.shape == (3,) else 0.0
        if not np.isfinite(norm) or norm == 0.0:
            raise ValueError(f"axis must be a finite non-zero (3,) vector, got {axis!r}")
        z_target = z_target / norm
    if q0 is None:
        raise ValueError("q0 is required: it selects the IK branch")
    q = chain._q(q0).copy()
    rows = 3 if z_target is None else 6
    for _ in range(max_iter):
        t, jac = chain.jacobian(q)
        err = np.empty(rows)
        err[:3] = target - t[:3, 3]
        if z_target is not None:
            # Rotation taking the current z onto the target z, as an angular velocity.
            z = t[:3, 2]
            cross = np.cross(z, z_target)
            s = np.linalg.norm(cross)
            angle = math.atan2(s, float(z @ z_target))
            err[3:] = cross * (angle / s) if s > 1e-15 else 0.0
            if s <= 1e-15 and angle > 1.0:
                # Exactly opposite: any perpendicular axis turns it round.
                perp = np.cross(z, [1.0, 0.0, 0.0])
                if np.linalg.norm(perp) < 1e-6:
                    perp = np.cross(z, [0.0, 1.0, 0.0])
                err[3:] = perp / np.linalg.norm(perp) * math.pi
        if np.linalg.norm(err[:3]) < tol and (rows == 3 or np.linalg.norm(err[3:]) < tol):
            return q
        j = jac[:rows]
        # Damping shrinks near the solution so the last steps are Gauss-Newton.
        lam2 = damping**2 * min(1.0, float(err @ err) * 1e2)
        dq = j.T @ np.linalg.solve(j @ j.T + lam2 * np.eye(rows), err)
        # A step cap keeps the linearisation honest far from the target.
        step = np.max(np.abs(dq))
        if step > 0.2:
            dq *= 0.2 / step
        q = np.clip(q + dq, chain.lower, chain.upper)
    raise ValueError(
        f"position {target.tolist()} (axis {None if z_target is None else z_target.tolist()}) "
        f"not reached within {tol} after {max_iter} iterations from q0={np.asarray(q0).tolist()}"
    )


def rcm_error(point, a, b) -> float:
    """Distance (m) from ``point`` (the trocar) to the line through ``a`` and ``b`` (the shaft)."""
    p, a, b = (np.asarray(v, dtype=np.float64) for v in (point, a, b))
    for name, v in (("point", p), ("a", a), ("b", b)):
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be a finite (3,) array, got {v.tolist()}")
    d = b - a
    n = np.linalg.norm(d)
    if n == 0.0:
        raise ValueError("a and b must differ: they define the shaft line")
    return float(np.linalg.norm(np.cross(p - a, d)) / n)
