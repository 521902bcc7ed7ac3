"""Executing a :class:`~rmis.palpation.plan.SweepPlan` through the controller on the plant.

The RCM impedance controller (``rmis.control``) drives the plant's UR5e through the trocar, one
2 ms tick at a time (``rmis.control.run``, the tick loop teleoperation uses too), along the
plan's segments in execution order (``plan.segments()``: move, path, move, …):

* a **sweep path** is followed at ``speed`` (default 1 mm/s, the seed paper's), after a short
  ``dwell`` at its first point (the admittance and the tissue's relaxation settle; not recorded);
* the **moves** (approach, transfer, retract) run at ``travel_speed`` (default 10 mm/s) and are
  not recorded as samples; their part in the air (the probe ``tare_clearance`` or more above the
  surface) tares the sensor.

Path points are probe points: the ball's lowest point, ``depth`` below the surface along the
normal. The controller is therefore asked for the ball centre ``point + R · normal`` (R the probe
radius, 1 mm), and a measured ball centre is recorded as the probe point ``tip − R · normal``.

**The force is the sensor's**, never the plant's true contact force: the measured wrench (noisy,
500 Hz, drifting bias) in the sensor frame, less the tare of the last in-air stretch, rotated into
the phantom frame with the tool orientation the plant reports. The map value is its component
along the surface normal (the tissue pushes the probe back out, so pressing gives a positive
force). The full wrench (force, and moment about the sensor origin, phantom axes) is kept.

**Decimation** (``bin_length``, default 0.1 mm): at 1 mm/s and 500 Hz the probe advances 2 µm per
tick, far finer than anything a 2 mm ball resolves. The ticks of a path are averaged in bins of
``bin_length`` of *commanded* path length: each sample is the mean time, probe point, normal,
normal force and wrench of its bin (≈50 ticks at the defaults, so the 3 mN sensor noise drops to
≈0.4 mN per sample). ``bin_length=None`` keeps every tick.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from rmis._validate import frozen, non_negative, positive
from rmis.control import (
    ControllerParams,
    RcmImpedanceController,
    RunLog,
    Trajectory,
    controller_for,
    resample,
    run,
)
from rmis.plant.robot import quat_matrix

from .plan import Move, SweepPath, SweepPlan

__all__ = [
    "DEFAULT_BIN_LENGTH",
    "DEFAULT_SPEED",
    "DEFAULT_STIFFNESS",
    "DEFAULT_TRAVEL_SPEED",
    "Execution",
    "SweepRecord",
    "execute_plan",
    "palpation_params",
]

DEFAULT_SPEED = 1e-3  # m/s along a sweep path (the seed paper's)
DEFAULT_TRAVEL_SPEED = 10e-3  # m/s for approach, transfer and retract moves
DEFAULT_BIN_LENGTH = 0.1e-3  # m of commanded path per recorded sample
DEFAULT_DWELL = 6.0  # s at the first point of each path before recording (3 relaxation times)
DEFAULT_TARE_CLEARANCE = 1e-3  # m above the surface for a tick to count as in the air
#: Admittance stiffness (N/m, every axis) of :func:`palpation_params`: the tip yields by F/K, so
#: 2000 N/m gives 0.1 mm at the 0.2 N of a 3 mm indentation of 30 kPa tissue (the controller's
#: default 400 N/m would give 0.5 mm, a sixth of the indentation).
DEFAULT_STIFFNESS = 2000.0


def palpation_params(stiffness: float = DEFAULT_STIFFNESS, **kw: Any) -> ControllerParams:
    """Controller settings for position-controlled palpation: the default
    :class:`~rmis.control.ControllerParams` with a stiffer admittance (``stiffness`` N/m on
    every axis, critically damped), so the probe holds its indentation. ``kw`` override fields.
    """
    k = positive(stiffness, "stiffness")
    return ControllerParams(stiffness=(k, k, k), **kw)


@dataclass(frozen=True, eq=False)
class SweepRecord:
    """What was measured along one sweep path; arrays are read-only, phantom frame, SI.

    Attributes
    ----------
    path : the :class:`SweepPath` executed.
    t : (K,) plant time of each sample (s; the mean over its bin).
    positions : (K, 3) measured probe points (the ball's lowest point along −normal; m).
    tip : (K, 3) measured ball centres (m).
    normals : (K, 3) unit surface normals (the path's, interpolated along it).
    force : (K,) measured normal force along the normal (N): the map value.
    wrench : (K, 6) measured wrench, tared: force on the probe (N) and its moment about the
        sensor origin (N·m), both in phantom axes.
    counts : (K,) control ticks averaged into each sample.
    length : (K,) commanded path length (from the path's start) of each sample (m; its bin's
        mean).
    """

    path: SweepPath
    t: np.ndarray
    positions: np.ndarray
    tip: np.ndarray
    normals: np.ndarray
    force: np.ndarray
    wrench: np.ndarray
    counts: np.ndarray
    length: np.ndarray

    def __post_init__(self) -> None:
        for name in ("t", "positions", "tip", "normals", "force", "wrench", "counts", "length"):
            object.__setattr__(self, name, frozen(np.asarray(getattr(self, name))))

    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        """Recorded time on the path (s), from the first sample to the last."""
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    def profile(self) -> tuple[np.ndarray, np.ndarray]:
        """``(L_p, force)``: the path coordinate of each sample (``SweepPath.coordinate_of`` of
        the measured probe points) and its normal force, for TL-2's edge detection."""
        return self.path.coordinate_of(self.positions, self.normals), self.force.copy()


@dataclass(frozen=True, eq=False)
class Execution:
    """An executed plan: one :class:`SweepRecord` per path (iterate it), and the totals.

    ``duration`` is the simulated (robot) time of the whole execution, moves included (s);
    ``sweep_time`` the part spent on the paths (dwells included), ``travel_time`` the rest.
    ``fault`` is the controller's fault (``"none"`` if none): a faulted run stops there and
    ``records`` hold the paths finished before it.
    """

    records: tuple[SweepRecord, ...]
    plan: SweepPlan
    duration: float
    sweep_time: float
    travel_time: float
    ticks: int
    speed: float
    travel_speed: float
    bin_length: float | None
    retractions: int
    max_rcm_error: float
    fault: str = "none"
    fault_reason: str = ""

    def __len__(self) -> int:
        return len(self.records)

    def __iter__(self) -> Iterator[SweepRecord]:
        return iter(self.records)

    def __getitem__(self, i: int) -> SweepRecord:
        return self.records[i]

    @property
    def ok(self) -> bool:
        return self.fault == "none"

    def samples(self) -> dict[str, np.ndarray]:
        """All records' samples concatenated: ``positions``, ``normals``, ``force``, ``wrench``,
        ``t`` (the force map's input)."""
        recs = [r for r in self.records if len(r)]
        if not recs:
            return {
                "positions": np.empty((0, 3)),
                "normals": np.empty((0, 3)),
                "force": np.empty(0),
                "wrench": np.empty((0, 6)),
                "t": np.empty(0),
            }
        return {
            name: np.concatenate([getattr(r, name) for r in recs])
            for name in ("positions", "normals", "force", "wrench", "t")
        }

    def profiles(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """``record.profile()`` of every record, in path order."""
        return [r.profile() for r in self.records]


# ============================================================================ trajectories


def _move_normals(move: Move, before: SweepPath | None, after: SweepPath | None) -> np.ndarray:
    """Normals along a move's points: blended from the path it leaves to the one it joins."""
    ends = [p for p in (before, after) if p is not None]
    na = before.normals[-1] if before is not None else ends[0].normals[0]
    nb = after.normals[0] if after is not None else ends[0].normals[-1]
    seg = np.linalg.norm(np.diff(move.points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    f = s / s[-1] if s[-1] > 0 else np.zeros_like(s)
    n = (1 - f)[:, None] * na + f[:, None] * nb
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.where(norm > 1e-9, n / np.where(norm > 1e-9, norm, 1.0), np.array([0, 0, 1.0]))


def _bin_means(index: np.ndarray, n_bins: int, values: np.ndarray) -> np.ndarray:
    counts = np.bincount(index, minlength=n_bins).astype(float)
    if values.ndim == 1:
        return np.bincount(index, weights=values, minlength=n_bins) / counts
    return np.column_stack(
        [
            np.bincount(index, weights=values[:, j], minlength=n_bins) / counts
            for j in range(values.shape[1])
        ]
    )


# ============================================================================ execution


def execute_plan(
    plan: SweepPlan,
    plant: Any,
    controller: RcmImpedanceController | None = None,
    *,
    speed: float = DEFAULT_SPEED,
    travel_speed: float = DEFAULT_TRAVEL_SPEED,
    bin_length: float | None = DEFAULT_BIN_LENGTH,
    dwell: float = DEFAULT_DWELL,
    tare: bool = True,
    tare_clearance: float = DEFAULT_TARE_CLEARANCE,
    surface: Any = None,
    progress: Callable[[float], None] | None = None,
) -> Execution:
    """Execute ``plan`` through ``controller`` on ``plant`` and record every sweep path.

    Parameters
    ----------
    plan : the :class:`SweepPlan` (raster or edge scans), in the plant's phantom frame.
    plant : a :class:`rmis.plant.Plant`. Execution continues from its current state (reset it
        first, or use a fresh plant, for a repeatable run: the sensor noise comes from the
        plant's seed).
    controller : an :class:`rmis.control.RcmImpedanceController` of this plant; default
        ``rmis.control.controller_for(plant, params=palpation_params())``. It is reset
        (``idle``) before the first tick and runs continuously through the plan.
    speed : along the sweep paths (m/s).
    travel_speed : along the moves (m/s).
    bin_length : commanded path length averaged into one sample (m); ``None`` keeps every tick.
    dwell : time held at each path's first point before recording (s).
    tare : subtract, from each path's wrench, the mean measured wrench of the in-air part of the
        move before it (the probe at least ``tare_clearance`` above ``surface``).
    surface : the surface the plan was made on (``height_normal``); default the phantom's.
    progress : called with the fraction of ticks done (0 … 1) after each segment.

    Returns an :class:`Execution`; a controller fault ends it early (``fault`` says why).
    """
    if not isinstance(plan, SweepPlan):
        raise ValueError(f"plan: must be a SweepPlan, got {type(plan).__name__}")
    speed = positive(speed, "speed")
    travel_speed = positive(travel_speed, "travel_speed")
    if bin_length is not None:
        bin_length = positive(bin_length, "bin_length")
    dwell = non_negative(dwell, "dwell")
    tare_clearance = non_negative(tare_clearance, "tare_clearance")
    if controller is None:
        controller = controller_for(plant, params=palpation_params())
    surface = plant.phantom.surface if surface is None else surface
    dt = float(plant.dt)
    radius = float(plant.contact.params.probe_radius)

    # Every segment as per-tick desired ball centres, planned before the first tick. The first
    # is a transit from where the tip is now to the approach's start, over the higher of both.
    segments = plan.segments()
    paths = plan.paths
    here = np.asarray(plant.state.tip_position, dtype=np.float64)
    start = segments[0].points[0] + radius * paths[0].normals[0]
    top = max(float(here[2]), float(start[2]))
    transit = np.array([here, [here[0], here[1], top], [start[0], start[1], top], start])
    pos = resample(transit, travel_speed, dt).positions[1:]

    def in_air(ball_bottom: np.ndarray) -> np.ndarray:
        if not tare:
            return np.zeros(len(ball_bottom), dtype=bool)
        h, _ = surface.height_normal(ball_bottom[:, :2])
        with np.errstate(invalid="ignore"):
            return ~np.isfinite(h) | (ball_bottom[:, 2] - h > tare_clearance)

    planned = [_Leg(None, pos, air=in_air(pos - [0.0, 0.0, radius]))]
    for i, seg in enumerate(segments):
        if isinstance(seg, SweepPath):
            r = resample(seg.points, speed, dt)
            nrm = _unit(r.along(seg.normals)[1:])
            first = seg.points[0] + radius * seg.normals[0]
            hold = np.repeat(first[None, :], round(dwell / dt), axis=0)
            centre = np.vstack([hold, r.positions[1:] + radius * nrm])
            planned.append(_Leg(seg, centre, normals=nrm, length=r.length[1:], hold=len(hold)))
        else:
            k = i // 2  # moves[k] lies between paths[k - 1] and paths[k]
            before = paths[k - 1] if k >= 1 else None
            after = paths[k] if k < len(paths) else None
            r = resample(seg.points, travel_speed, dt)
            nrm = _unit(r.along(_move_normals(seg, before, after))[1:])
            pos = r.positions[1:]
            planned.append(_Leg(seg, pos + radius * nrm, air=in_air(pos)))
    total_ticks = sum(len(leg.centre) for leg in planned)

    controller.reset()
    bias = np.zeros(6)
    records: list[SweepRecord] = []
    done = sweep_ticks = travel_ticks = 0
    max_rcm = 0.0
    fault, reason = "none", ""
    for leg in planned:
        n = len(leg.centre)
        trajectory = Trajectory(t=np.arange(n) * dt, positions=leg.centre)
        log = run(plant, controller, trajectory, reset=False)
        if leg.air is not None:
            w = log.wrench[leg.air]
            w = w[w[:, 0] == w[:, 0]]  # not a dropout (NaN)
            if len(w):
                bias = w.sum(axis=0) / len(w)
            travel_ticks += n
        else:
            assert isinstance(leg.segment, SweepPath)
            assert leg.normals is not None and leg.length is not None
            rec = _tail(log, leg.hold)
            if len(rec.t):
                max_rcm = max(max_rcm, float(np.max(rec.rcm_error)))
            sweep_ticks += n
            records.append(
                _record(leg.segment, rec, bias, leg.normals, leg.length, radius, bin_length)
            )
        done += n
        if progress is not None:
            progress(done / total_ticks)
        if log.fault != "none":
            fault, reason = log.fault, log.fault_reason
            break
    retractions = controller.state.retractions
    return Execution(
        records=tuple(records),
        plan=plan,
        duration=(sweep_ticks + travel_ticks) * dt,
        sweep_time=sweep_ticks * dt,
        travel_time=travel_ticks * dt,
        ticks=sweep_ticks + travel_ticks,
        speed=speed,
        travel_speed=travel_speed,
        bin_length=bin_length,
        retractions=int(retractions),
        max_rcm_error=float(max_rcm),
        fault=fault,
        fault_reason=reason,
    )


@dataclass(frozen=True, eq=False)
class _Leg:
    """One segment as the loop drives it: per-tick desired ball centres (the path's dwell at its
    first point first), and what is needed to record it (a path) or tare on it (a move)."""

    segment: Move | SweepPath | None  # None: the transit from where the tip starts
    centre: np.ndarray  # (hold + K, 3)
    air: np.ndarray | None = None  # a move's ticks with the probe in the air (the tare)
    normals: np.ndarray | None = None  # a path's (K, 3) normals along it
    length: np.ndarray | None = None  # a path's (K,) commanded path length
    hold: int = 0  # a path's dwell ticks


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@dataclass(frozen=True, eq=False)
class _Ticks:
    """The recorded ticks of a path (its dwell dropped)."""

    t: np.ndarray
    tip: np.ndarray
    quat: np.ndarray
    wrench: np.ndarray
    rcm_error: np.ndarray


def _tail(log: RunLog, hold: int) -> _Ticks:
    return _Ticks(
        log.t[hold:],
        log.tip_position[hold:],
        log.tip_orientation[hold:],
        log.wrench[hold:],
        log.rcm_error[hold:],
    )


def _record(
    path: SweepPath,
    ticks: _Ticks,
    bias: np.ndarray,
    normals: np.ndarray,
    ss: np.ndarray,
    radius: float,
    bin_length: float | None,
) -> SweepRecord:
    """Per-tick measurements of one path, less the tare ``bias`` → a (decimated) record."""
    t, tip = ticks.t, ticks.tip
    wrench_sensor = ticks.wrench - bias
    good = np.isfinite(wrench_sensor).all(axis=1)  # dropouts carry no force
    rot = quat_matrix(ticks.quat)
    force = np.einsum("nij,nj->ni", rot, wrench_sensor[:, :3])
    torque = np.einsum("nij,nj->ni", rot, wrench_sensor[:, 3:])
    wrench = np.column_stack([force, torque])
    fn = np.einsum("ij,ij->i", force, normals)
    probe = tip - radius * normals
    t, tip, probe, normals, fn, wrench, ss = (
        a[good] for a in (t, tip, probe, normals, fn, wrench, ss)
    )
    if bin_length is None or len(t) == 0:
        counts = np.ones(len(t), dtype=np.int64)
        return SweepRecord(path, t, probe, tip, normals, fn, wrench, counts, ss)
    idx = np.floor(ss / bin_length).astype(np.int64)
    _, idx = np.unique(idx, return_inverse=True)
    nb = int(idx.max()) + 1
    counts = np.bincount(idx, minlength=nb)
    nrm = _bin_means(idx, nb, normals)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    return SweepRecord(
        path=path,
        t=_bin_means(idx, nb, t),
        positions=_bin_means(idx, nb, probe),
        tip=_bin_means(idx, nb, tip),
        normals=nrm,
        force=_bin_means(idx, nb, fn),
        wrench=_bin_means(idx, nb, wrench),
        counts=counts,
        length=_bin_means(idx, nb, ss),
    )
