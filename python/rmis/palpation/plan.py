"""A palpation plan: the sweep paths in execution order and the moves between them.

Both planners (:mod:`~rmis.palpation.raster`, :mod:`~rmis.palpation.edge_scan`) return a
:class:`SweepPlan`; :func:`plan_with_moves` adds the approach, transfer and retract moves,
lifted to a clearance above the surface so that no move drags the probe through the tissue.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from rmis._validate import choice, finite_array, frozen

__all__ = ["MOVE_KINDS", "PATH_KINDS", "Move", "SweepPath", "SweepPlan", "plan_with_moves"]

PATH_KINDS = ("raster", "edge-scan")
MOVE_KINDS = ("approach", "transfer", "retract")

# Transfer moves are checked for clearance at this spacing (m): finer than any curvature of
# tissue that matters over a few millimetres of travel.
_TRANSFER_STEP = 1e-3


@dataclass(frozen=True, eq=False)
class SweepPath:
    """One sweep, in execution order; arrays are read-only.

    Attributes
    ----------
    points : (N, 3) probe targets on the offset surface (m).
    normals : (N, 3) unit outward surface normals at the surface points above them.
    kind : ``"raster"`` or ``"edge-scan"``.
    index : position in its plan's execution order.
    depth : how far below the surface the path runs, along the normal (m).
    origin, axis : (2,) top view: the path coordinate of a surface point ``q`` is
        ``(q_xy - origin) · axis``. For an edge scan, ``origin`` is the inner end and ``axis``
        the outline's outward normal (whichever way the path is executed); for a raster path,
        the start of its regression line and the sweep direction.
    tumour : edge scan: index of the tumour it crosses; -1 for raster paths.
    crossing : edge scan: the coordinate (m) at which it crosses the force-map outline.
    arc : edge scan: where it crosses the outline, as a fraction [0, 1) of the outline's
        perimeter counter-clockwise from the first crossing (the order of the edge points
        around the outline, whatever the execution order).
    """

    points: np.ndarray
    normals: np.ndarray
    kind: str
    index: int
    depth: float
    origin: np.ndarray
    axis: np.ndarray
    tumour: int = -1
    crossing: float = math.nan
    arc: float = math.nan

    def __post_init__(self) -> None:
        choice(self.kind, "kind", PATH_KINDS)
        for name in ("points", "normals", "origin", "axis"):
            object.__setattr__(self, name, frozen(np.asarray(getattr(self, name), float)))
        if self.points.ndim != 2 or self.points.shape[1] != 3 or len(self.points) < 2:
            raise ValueError(f"points: must have shape (N >= 2, 3), got {self.points.shape}")
        if self.normals.shape != self.points.shape:
            raise ValueError(f"normals: must have shape {self.points.shape}")

    @property
    def surface_points(self) -> np.ndarray:
        """(N, 3) the surface points above the targets, ``points + depth · normals``."""
        return self.points + self.depth * self.normals

    @property
    def length(self) -> float:
        """Length of the polyline through ``points`` (m)."""
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())

    def coordinate(self, xy: Any) -> np.ndarray:
        """Path coordinate (m) of top-view surface points ``xy`` (N, 2)."""
        a = np.asarray(xy, dtype=np.float64)
        return (a[..., :2] - self.origin) @ self.axis

    def coordinate_of(self, positions: Any, normals: Any = None) -> np.ndarray:
        """Path coordinate (m) of probe positions (N, 3): each is lifted by ``depth`` along its
        normal (``normals`` (N, 3), or the normal of the nearest path target) to the surface
        point whose top view the coordinate measures."""
        p = finite_array(positions, "positions", (None, 3))
        if normals is None:
            _, idx = cKDTree(self.points).query(p)
            n = self.normals[idx]
        else:
            n = finite_array(normals, "normals", (len(p), 3))
        return self.coordinate((p + self.depth * n)[:, :2])


@dataclass(frozen=True, eq=False)
class Move:
    """A non-sweeping motion: ``"approach"`` (down onto the first path), ``"transfer"`` (up off
    one path, across at the clearance, down onto the next) or ``"retract"`` (up off the last)."""

    points: np.ndarray
    kind: str

    def __post_init__(self) -> None:
        choice(self.kind, "kind", MOVE_KINDS)
        object.__setattr__(self, "points", frozen(np.asarray(self.points, float)))

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())


@dataclass(frozen=True, eq=False)
class SweepPlan:
    """Sweep paths and the moves around them: ``moves[0]`` approaches ``paths[0]``,
    ``moves[i]`` goes from ``paths[i-1]`` to ``paths[i]``, ``moves[-1]`` retracts."""

    paths: tuple[SweepPath, ...]
    moves: tuple[Move, ...]
    depth: float
    clearance: float
    settings: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if len(self.moves) != len(self.paths) + 1:
            raise ValueError(
                f"moves: need len(paths) + 1 = {len(self.paths) + 1} moves, got {len(self.moves)}"
            )

    def __len__(self) -> int:
        return len(self.paths)

    @property
    def sweep_length(self) -> float:
        """Total length swept in contact (m)."""
        return float(sum(p.length for p in self.paths))

    @property
    def travel_length(self) -> float:
        """Total length of the approach, transfer and retract moves (m)."""
        return float(sum(m.length for m in self.moves))

    @property
    def total_length(self) -> float:
        return self.sweep_length + self.travel_length

    def segments(self) -> list[Move | SweepPath]:
        """Everything in execution order: move, path, move, …, path, move."""
        out: list[Move | SweepPath] = []
        for move, path in zip(self.moves, self.paths, strict=False):
            out += [move, path]
        out.append(self.moves[-1])
        return out


def _transfer(
    surface: Any,
    a: np.ndarray,
    na: np.ndarray,
    b: np.ndarray,
    nb: np.ndarray,
    depth: float,
    clearance: float,
) -> np.ndarray:
    """Up from ``a`` along its normal to ``clearance`` above the surface, across, down to ``b``;
    the crossing is raised wherever the tissue under it would come closer than ``clearance``."""
    lift = depth + clearance
    a_up, b_up = a + lift * na, b + lift * nb
    n_mid = max(math.ceil(np.linalg.norm(b_up - a_up) / _TRANSFER_STEP) - 1, 0)
    mid = a_up + (b_up - a_up) * (np.arange(1, n_mid + 1) / (n_mid + 1))[:, None]
    if n_mid:
        h, _ = surface.height_normal(mid[:, :2])
        floor = np.where(np.isfinite(h), h + clearance, -np.inf)
        mid[:, 2] = np.maximum(mid[:, 2], floor)
    return np.vstack([a, a_up, mid, b_up, b])


def plan_with_moves(
    surface: Any,
    paths: list[SweepPath],
    depth: float,
    clearance: float,
    settings: dict[str, Any],
) -> SweepPlan:
    """``paths`` (execution order) with the moves around them, ``clearance`` above ``surface``."""
    if not paths:
        raise ValueError("surface: no sweep path fits on the tissue with these settings")
    lift = depth + clearance
    first, last = paths[0], paths[-1]
    moves = [
        Move(np.vstack([first.points[0] + lift * first.normals[0], first.points[0]]), "approach")
    ]
    for prev, nxt in itertools.pairwise(paths):
        pts = _transfer(
            surface,
            prev.points[-1],
            prev.normals[-1],
            nxt.points[0],
            nxt.normals[0],
            depth,
            clearance,
        )
        moves.append(Move(pts, "transfer"))
    moves.append(
        Move(np.vstack([last.points[-1], last.points[-1] + lift * last.normals[-1]]), "retract")
    )
    return SweepPlan(tuple(paths), tuple(moves), depth, clearance, settings)
