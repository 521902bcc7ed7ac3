"""RCM impedance controller: the cost of one 500 Hz control step, against the loop budget.

A 10 mm/s raster sweep with a perfect servo (the command is the next measurement) and a small
contact wrench, so the step does what it does on the plant: FK of the measured joints, the
admittance, the slew, the RCM aim and the warm-started IK. Timed in blocks of ticks and divided,
median of the blocks:

* ``controller_step``: ``rmis._core.control.RcmImpedanceController.step`` called from Python
  (the binding's conversions included); peer: the 2 ms loop budget.
* ``controller_step_py``: the same through the ``rmis.control`` wrapper (task-frame conversion);
  peer: the 2 ms loop budget.
* ``controller_step``, peer ``kdl ik``: the plant's KDL damped-least-squares IK
  (``Kinematics.ik``: position + shaft axis through the trocar, warm-started, tolerance 1e-10)
  solving the same targets, one per tick; the controller does more per tick than this peer.

    python tools/bench/bench_controller.py [--repeats 5] [--json]
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

_HERE = Path(__file__).resolve().parent
_ROOT = _HERE.parents[1]
for p in (_HERE, _ROOT / "python"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from _common import parse_args, print_rows, row  # noqa: E402
from rmis import _core  # noqa: E402
from rmis.control import ControllerParams, RcmImpedanceController  # noqa: E402
from rmis.plant.robot import kinematics_from_urdf, tool_urdf_path  # noqa: E402

BUDGET = 0.002  # s: one tick at 500 Hz
HOME = np.array([0.0, -1.36, 1.76, -1.97, -np.pi / 2, 0.0])
BLOCK = 500  # ticks per timed block


def _targets(tip0: np.ndarray, n: int, dt: float = 0.002) -> np.ndarray:
    """A raster at 10 mm/s: lines along x, 20 mm long, 4 mm apart, 3 mm below the start."""
    t = np.arange(n) * dt
    s = (t * 0.01) % 0.04  # 20 mm out, 20 mm back
    x = np.where(s < 0.02, s, 0.04 - s) - 0.01
    y = np.floor(t * 0.01 / 0.04) * 0.004 - 0.008
    return tip0 + np.column_stack([x, y, np.full(n, -0.003)])


def _time_blocks(step, n_blocks: int) -> float:
    """Median seconds per call of ``step(k)`` over ``n_blocks`` blocks of BLOCK calls."""
    per = []
    k = 0
    for _ in range(n_blocks):
        t0 = time.perf_counter()
        for _ in range(BLOCK):
            step(k)
            k += 1
        per.append((time.perf_counter() - t0) / BLOCK)
    return statistics.median(per)


def run(json_out: bool = False, repeats: int = 5) -> list[dict]:
    kin = kinematics_from_urdf(tool_urdf_path(), tip="tip")
    tip0 = kin.fk(HOME)[:3, 3]
    shaft0 = kin.fk(HOME)[:3, 2]
    trocar = tip0 - 0.1 * shaft0
    n_blocks = max(repeats, 5)
    n = BLOCK * (n_blocks + 1)
    targets = _targets(tip0, n)
    wrench = np.array([0.01, -0.02, 0.3, 0.0, 0.0, 0.0])

    # The bare C++ controller, and the wrapper (identity task frame) on its own copy.
    core = _core.control.RcmImpedanceController(
        kin, ControllerParams().to_core(0.002, trocar, np.eye(3))
    )
    ctrl = RcmImpedanceController(kin, trocar)
    state = {"q": HOME.copy()}

    def core_step(k: int) -> None:
        state["q"] = core.step(targets[k], wrench, state["q"], None)

    def py_step(k: int) -> None:
        state["q"] = ctrl.step(targets[k], wrench, state["q"])

    for _ in range(BLOCK):  # warm-up: reach the raster
        core_step(0)
    t_core = _time_blocks(core_step, n_blocks)
    iters = core.state.ik_iterations
    ctrl.reset()
    state["q"] = HOME.copy()
    for _ in range(BLOCK):
        py_step(0)
    t_py = _time_blocks(py_step, n_blocks)

    # The plant's IK of the same tip with the shaft through the trocar, warm-started.
    q_ik = {"q": HOME.copy()}

    def ik_step(k: int) -> None:
        x = targets[k]
        q_ik["q"] = kin.ik(x, x - trocar, q_ik["q"])

    ik_step(0)
    t_ik = _time_blocks(ik_step, max(2, n_blocks // 2))

    rows = [
        row(
            "controller_step",
            t_core,
            "2 ms loop budget",
            BUDGET,
            us_per_step=t_core * 1e6,
            goal_us=50.0,
            ik_iterations=iters,
        ),
        row("controller_step_py", t_py, "2 ms loop budget", BUDGET, us_per_step=t_py * 1e6),
        row(
            "controller_step",
            t_core,
            "kdl ik (Kinematics.ik)",
            t_ik,
            us_per_step=t_core * 1e6,
            peer_us_per_step=t_ik * 1e6,
        ),
    ]
    print_rows(rows, json_out)
    return rows


def main(argv=None) -> None:
    args = parse_args(argv, __doc__.splitlines()[0])
    run(args.json, args.repeats)


if __name__ == "__main__":
    main()
