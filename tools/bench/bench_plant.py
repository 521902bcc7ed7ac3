#!/usr/bin/env python3
"""Real-time factor of the plant loop: PyBullet UR5e + contact model + F/T sensor at 500 Hz.

The tip sweeps the ``planar`` phantom in contact (2 mm indentation, a ±15 mm sinusoidal sweep
across the tumour at about 9 mm/s peak, shaft through the trocar). Joint commands are precomputed
by IK (every 10th tick, linear in joint space between) so that only ``Plant.step`` is timed. The
score is simulated seconds per wall second, the median of several runs; the peer is real time.

    python tools/bench/bench_plant.py [--runs 5] [--seconds 10] [--json]

Columns as every benchmark's (``_common.print_rows``): ``kernel, rmis_s, peer_s, ratio`` =
``plant_loop, wall_s, sim_s, realtime_factor``, the peer being real time.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

_ROOT = Path(__file__).resolve().parents[2]
if str(_ROOT / "python") not in sys.path:  # run from a source tree without an install
    sys.path.insert(0, str(_ROOT / "python"))

from _common import print_rows  # noqa: E402
from rmis.plant.plant import Plant  # noqa: E402

DEPTH = 2e-3  # indentation (m)
AMPLITUDE = 0.015  # sweep half-width (m)
PERIOD = 10.0  # s per back-and-forth sweep
IK_EVERY = 10  # ticks between IK solutions


def _commands(plant: Plant, seconds: float) -> np.ndarray:
    """Joint commands (n_ticks, 6) for the sweep, with a 0.2 s approach from home."""
    n = round(seconds / plant.dt)
    t = np.arange(0, n + IK_EVERY, IK_EVERY) * plant.dt
    radius = float(plant.contact.params.probe_radius)
    z_touch = radius - DEPTH
    z_home = float(plant.state.tip_position[2])
    approach = np.clip(t / 0.2, 0.0, 1.0)
    x = AMPLITUDE * np.sin(2 * np.pi * t / PERIOD) * approach
    z = z_home + (z_touch - z_home) * approach
    q = plant.home_q
    keys = []
    for xi, zi in zip(x, z, strict=True):
        q = plant.ik([xi, 0.0, zi], q0=q)
        keys.append(q)
    keys = np.array(keys)
    ticks = np.arange(n)
    out = np.empty((n, 6))
    for j in range(6):
        out[:, j] = np.interp(ticks, np.arange(len(keys)) * IK_EVERY, keys[:, j])
    return out


def _one_run(plant: Plant, commands: np.ndarray) -> tuple[float, float, int, float]:
    plant.reset()
    contact_ticks = 0
    step = plant.step
    cpu0 = time.process_time()
    start = time.perf_counter()
    for q in commands:
        contact_ticks += step(q).in_contact
    wall = time.perf_counter() - start
    # CPU time too: on a shared machine it shows what the loop costs when it has a core.
    cpu = time.process_time() - cpu0
    return wall, len(commands) * plant.dt, contact_ticks, cpu


def run(
    json_out: bool = False, runs: int = 5, seconds: float = 10.0, phantom: str = "planar"
) -> list[dict]:
    """Time the loop, print its row (JSON with ``json_out``) and return it."""
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    if not seconds > 0:
        raise ValueError(f"seconds must be > 0, got {seconds}")
    with Plant(phantom) as plant:
        commands = _commands(plant, seconds)
        # One untimed run first: the contact model builds its per-phantom tables on first
        # contact, a set-up cost, not a loop cost.
        _one_run(plant, commands[: min(len(commands), 200)])
        results = [_one_run(plant, commands) for _ in range(runs)]
    walls = [r[0] for r in results]
    wall = statistics.median(walls)
    sim = results[0][1]
    contact_fraction = results[0][2] / len(commands)
    row = {
        "kernel": "plant_loop",
        "rmis_s": wall,
        "peer": "real time",
        "peer_s": sim,
        "ratio": sim / wall,
        "wall_s": wall,
        "sim_s": sim,
        "realtime_factor": sim / wall,
        "us_per_tick": wall / len(commands) * 1e6,
        "runs": runs,
        "wall_s_all": walls,
        "cpu_s": statistics.median(r[3] for r in results),
        "cpu_realtime_factor": sim / statistics.median(r[3] for r in results),
        "phantom": phantom,
        "contact_fraction": contact_fraction,
    }
    rows = [row]
    print_rows([{k: v for k, v in row.items() if k != "wall_s_all"}], json_out)
    if not json_out:
        print(
            f"# {row['us_per_tick']:.1f} us per 2 ms tick, {row['realtime_factor']:.1f}x real "
            f"time (median of {runs}; {row['cpu_realtime_factor']:.1f}x on CPU time), in "
            f"contact {100 * contact_fraction:.0f}% of ticks"
        )
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--phantom", default="planar")
    ap.add_argument("--json", action="store_true", help="print JSON instead of the table")
    ap.add_argument("--json-out", type=Path, default=None, help="also write JSON to this file")
    args = ap.parse_args(argv)
    rows = run(args.json, runs=args.runs, seconds=args.seconds, phantom=args.phantom)
    if args.json_out is not None:
        args.json_out.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
