"""Desired-tip trajectories, one point per control tick, and the one resampling of a polyline at a
speed that every trajectory (the operator's intents, the palpation plan's segments) comes from.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from rmis._validate import finite_array, positive
from rmis.geometry.lines import sample_count

__all__ = ["Resampled", "Trajectory", "resample"]


@dataclass(frozen=True)
class Trajectory:
    """Desired tip positions, one per control tick, in the task (phantom) frame.

    ``master``: the master-device stylus positions that produced them (operator models), or
    ``None``. ``force_reference``: a per-tick ``F_ref`` (N, task frame) or ``None`` to keep the
    controller's. ``roll``: a per-tick roll about the shaft (rad) or ``None`` for a free roll.
    """

    t: np.ndarray  # (N,) s, from 0 at the first tick
    positions: np.ndarray  # (N, 3) m
    intent: str = "path"
    master: np.ndarray | None = None  # (N, 3) m, master-device frame
    force_reference: np.ndarray | None = None  # (N, 3) N
    roll: np.ndarray | None = None  # (N,) rad

    def __post_init__(self) -> None:
        pos = finite_array(self.positions, "positions", (None, 3))
        if len(pos) == 0:
            raise ValueError(f"positions: must have shape (N, 3) with N >= 1, got {pos.shape}")
        t = finite_array(self.t, "t", (len(pos),))
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "t", t)
        for name, cols in (("master", 3), ("force_reference", 3), ("roll", None)):
            v = getattr(self, name)
            if v is not None:
                shape = (len(pos), cols) if cols else (len(pos),)
                object.__setattr__(self, name, finite_array(v, name, shape))

    def __len__(self) -> int:
        return len(self.positions)

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    def head(self, seconds: float) -> Trajectory:
        """The first ``seconds`` of the trajectory."""
        n = int(np.searchsorted(self.t, seconds, side="right"))
        n = max(n, 1)
        cut = {f.name: getattr(self, f.name) for f in fields(self)}
        for name in ("t", "positions", "master", "force_reference", "roll"):
            if cut[name] is not None:
                cut[name] = cut[name][:n]
        return Trajectory(**cut)


@dataclass(frozen=True, eq=False)
class Resampled:
    """A polyline traversed at constant speed, one sample per tick.

    ``positions`` (n + 1, 3) run from the first point to the last, evenly spaced (at most
    ``speed * dt`` apart); ``length`` (n + 1,) is the arc length of each sample and ``knots``
    (M,) that of the input points. ``positions[1:]`` are where the ticks end when the tip starts
    at the first point.
    """

    positions: np.ndarray
    length: np.ndarray
    knots: np.ndarray

    def along(self, values: np.ndarray) -> np.ndarray:
        """Per-point ``values`` (M, k) of the input polyline, interpolated at the samples."""
        v = np.asarray(values, dtype=np.float64)
        cols = [np.interp(self.length, self.knots, v[:, i]) for i in range(v.shape[1])]
        return np.column_stack(cols)


def resample(points: np.ndarray, speed: float, dt: float) -> Resampled:
    """``points`` (M >= 1, 3) as a polyline traversed at ``speed`` (m/s), a sample every ``dt``.

    A zero-length polyline gives one tick at its point; a length within 1e-9 of a whole number
    of steps does not get an extra tick for the rounding.
    """
    p = finite_array(points, "points", (None, 3))
    step = positive(speed, "speed") * positive(dt, "dt")
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    knots = np.concatenate([[0.0], np.cumsum(seg)])
    length = np.linspace(0.0, knots[-1], sample_count(knots[-1], step))
    pos = np.column_stack([np.interp(length, knots, p[:, i]) for i in range(3)])
    return Resampled(pos, length, knots)
