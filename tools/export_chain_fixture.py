#!/usr/bin/env python3
"""Write tests/cpp/fixtures/ur5e_chain.txt: the UR5e + tool joint table and PyBullet FK samples.

The joint table is what ``rmis.plant.robot.load_chain`` reads from the plant's URDF (the
arm in ``third_party/ur5e/ur5e.urdf`` with the default palpation tool appended), so the C++
gtests build the same KDL chain as the Python controller and plant do. The samples are tip
(ball centre) poses that PyBullet computes for random joint angles; they are composed from
PyBullet's own double-precision joint model (``getJointInfo``/``getDynamicsInfo``), because
``getLinkState`` rounds its output through single precision (about 1e-7 m).

    python tools/export_chain_fixture.py [--samples 128] [--seed 0] [--out PATH]

Re-run it whenever the URDF or the tool changes; kinematics_test checks KDL against the samples
within 1e-9 m / 1e-9 rad.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

_ROOT = Path(__file__).resolve().parents[1]
if str(_ROOT / "python") not in sys.path:  # run from a source tree without an install
    sys.path.insert(0, str(_ROOT / "python"))

from rmis.plant.robot import (  # noqa: E402
    BALL_RADIUS,
    DEFAULT_SHAFT_LENGTH,
    bullet_link_poses,
    load_chain,
    tool_urdf_path,
)

DEFAULT_OUT = _ROOT / "tests" / "cpp" / "fixtures" / "ur5e_chain.txt"


def _g(v: float) -> str:
    return repr(float(v))  # shortest string that round-trips the double


def export(out: Path = DEFAULT_OUT, samples: int = 128, seed: int = 0) -> Path:
    if samples < 100:
        raise ValueError(f"samples: the FK check needs >= 100 configurations, got {samples}")
    urdf = tool_urdf_path(DEFAULT_SHAFT_LENGTH, BALL_RADIUS)
    joints = load_chain(urdf, tip="tip")
    movable = [j for j in joints if j.movable]
    client = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        body = client.loadURDF(
            str(urdf), useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE
        )
        rng = np.random.default_rng(seed)
        lines = [
            "# UR5e + palpation tool: joint table from rmis.plant.robot.load_chain and tip poses",
            "# from PyBullet's joint model. Written by tools/export_chain_fixture.py; do not edit.",
            f"# urdf sha1 {hashlib.sha1(urdf.read_bytes()).hexdigest()} shaft_length "
            f"{DEFAULT_SHAFT_LENGTH} ball_radius {BALL_RADIUS} seed {seed}",
            "# joint NAME TYPE x y z roll pitch yaw axis_x axis_y axis_z lower upper velocity",
            "# sample q_1 .. q_n tip_x tip_y tip_z R_00 R_01 R_02 R_10 .. R_22",
            f"joints {len(joints)}",
        ]
        for j in joints:
            fields = [*j.xyz, *j.rpy, *j.axis, j.lower, j.upper, j.velocity]
            lines.append(f"joint {j.name} {j.type} " + " ".join(_g(v) for v in fields))
        lines.append(f"samples {samples}")
        for _ in range(samples):
            q = rng.uniform([j.lower for j in movable], [j.upper for j in movable])
            tip = bullet_link_poses(client, body, q)["tip"]
            values = [*q, *tip[:3, 3], *tip[:3, :3].ravel()]
            lines.append("sample " + " ".join(_g(v) for v in values))
    finally:
        client.disconnect()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=128)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = p.parse_args(argv)
    path = export(args.out, args.samples, args.seed)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
