"""TL-2's last step: a closed periodic spline through a tumour's edge points.

``method="polar"`` (default, the seed paper's: "in angle about the centroid"): the radius r(θ)
of the edge points about the centroid, interpolated by a periodic cubic spline in θ. Any r(θ)
> 0 is a simple closed curve, so the outline is always a valid polygon; it can only represent
outlines that are star-shaped about the centroid, which a tumour's (convex or mildly lobed)
outline is.

``method="xy"``: periodic cubic splines x(s), y(s) in the cumulative chord length s, with the
points in order of angle (``order="angle"``) or as given (``order="given"``, e.g. by the
arc-length position of their edge-scan paths around the force-map outline, ``SweepPath.arc``).
In the given order it can follow outlines that are not star-shaped about the centroid; a spline
that crosses itself raises.

Points at the same angle (closer than 1e-9 rad) are one point at their mean radius (polar) or
position (xy); in the given order, repeated consecutive points are dropped. ``smoothing`` > 0
fits a smoothing periodic spline instead (``scipy.interpolate.splrep(per=True)``) whose RMS
deviation from the points is at most ``smoothing`` (m), for noisy edge points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import CubicSpline, splev, splrep
from shapely.geometry import Polygon

from rmis._validate import choice, finite_array, frozen, integer, non_negative

__all__ = ["OUTLINE_METHODS", "SplineOutline", "spline_outline"]

OUTLINE_METHODS = ("polar", "xy")
OUTLINE_ORDERS = ("angle", "given")
MIN_POINTS = 4  # a cubic periodic spline needs four distinct knots
_SAME_ANGLE = 1e-9


@dataclass(frozen=True, eq=False)
class SplineOutline:
    """An estimated outline: ``vertices`` (M, 2) (m), counter-clockwise, not closed by a
    repeated vertex; ``centroid`` (2,) the centre of the angular parametrisation; ``points``
    (K, 2) the distinct edge points it was built from, in angle order."""

    vertices: np.ndarray
    centroid: np.ndarray
    points: np.ndarray
    method: str

    def __post_init__(self) -> None:
        for name in ("vertices", "centroid", "points"):
            object.__setattr__(self, name, frozen(np.asarray(getattr(self, name), float)))

    @property
    def polygon(self) -> Polygon:
        return Polygon(self.vertices)

    @property
    def area(self) -> float:
        return float(self.polygon.area)


def _merge_angles(theta: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Sort by angle and merge runs closer than ``_SAME_ANGLE`` (also across ±π)."""
    order = np.argsort(theta, kind="stable")
    theta, pts = theta[order], pts[order]
    groups = np.concatenate([[0], np.cumsum(np.diff(theta) > _SAME_ANGLE)])
    if len(theta) > 1 and theta[0] + 2 * math.pi - theta[-1] <= _SAME_ANGLE:
        groups[groups == groups[-1]] = 0
    n = groups.max() + 1
    count = np.bincount(groups, minlength=n).astype(float)
    return np.column_stack(
        [np.bincount(groups, weights=pts[:, i], minlength=n) / count for i in range(2)]
    )


def spline_outline(
    points: ArrayLike,
    centroid: ArrayLike | None = None,
    n_vertices: int = 256,
    method: str = "polar",
    smoothing: float = 0.0,
    order: str = "angle",
) -> SplineOutline:
    """The closed periodic spline outline through edge points (K, 2) or (K, 3) (x, y used).

    ``centroid`` (2,)/(3,) is the centre of the angles (default the points' mean); ``n_vertices``
    the number of vertices sampled (evenly in angle for ``"polar"``, in chord length for
    ``"xy"``). Needs at least 4 points at distinct angles; any order, unless ``order="given"``
    (``"xy"`` only). Raises ``ValueError`` on too few points, a point at the centroid, or a
    self-crossing spline.
    """
    method = choice(method, "method", OUTLINE_METHODS)
    order = choice(order, "order", OUTLINE_ORDERS)
    if order == "given" and method != "xy":
        raise ValueError("order: 'given' needs method='xy' (the polar spline orders by angle)")
    m = integer(n_vertices, "n_vertices", 8)
    smoothing = non_negative(smoothing, "smoothing")
    a = np.asarray(points, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] not in (2, 3):
        raise ValueError(f"points: must have shape (K, 2) or (K, 3), got {a.shape}")
    p = finite_array(a[:, :2], "points", (None, 2))
    if len(p) < MIN_POINTS:
        raise ValueError(
            f"points: a periodic cubic spline needs >= {MIN_POINTS} edge points, got {len(p)}"
        )
    if centroid is None:
        c = p.mean(axis=0)
    else:
        cc = np.asarray(centroid, dtype=np.float64).ravel()
        if cc.shape not in ((2,), (3,)):
            raise ValueError(f"centroid: must be (2,) or (3,), got shape {cc.shape}")
        c = finite_array(cc[:2], "centroid", (2,))
    d = p - c
    r = np.hypot(d[:, 0], d[:, 1])
    scale = float(r.max())
    if not scale > 0 or np.any(r <= 1e-9 * scale):
        raise ValueError("points: an edge point lies at the centroid (its angle is undefined)")
    theta = np.arctan2(d[:, 1], d[:, 0])
    if order == "given":
        keep = np.ones(len(p), dtype=bool)
        keep[1:] = np.any(p[1:] != p[:-1], axis=1)
        merged = p[keep]
        if len(merged) > 1 and np.array_equal(merged[0], merged[-1]):
            merged = merged[:-1]
    else:
        merged = _merge_angles(theta, p)
    if len(merged) < MIN_POINTS:
        raise ValueError(
            f"points: need >= {MIN_POINTS} edge points at distinct angles (or distinct, in the "
            f"given order), got {len(merged)}"
        )
    dm = merged - c
    th = np.arctan2(dm[:, 1], dm[:, 0])
    if method == "polar":
        rr = np.hypot(dm[:, 0], dm[:, 1])
        th_ext = np.append(th, th[0] + 2 * math.pi)
        r_ext = np.append(rr, rr[0])
        t = th[0] + 2 * math.pi * np.arange(m) / m
        if smoothing > 0:
            tck = splrep(th_ext, r_ext, k=3, per=True, s=len(rr) * smoothing**2)
            rt = splev(t, tck)
        else:
            rt = CubicSpline(th_ext, r_ext, bc_type="periodic")(t)
        # An overshoot below zero would turn the curve inside out; the centroid is the limit.
        rt = np.maximum(rt, 0.0)
        verts = c + rt[:, None] * np.column_stack([np.cos(t), np.sin(t)])
    else:
        closed = np.vstack([merged, merged[:1]])
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
        t = s[-1] * np.arange(m) / m
        if smoothing > 0:
            cols = [
                splev(t, splrep(s, closed[:, i], k=3, per=True, s=len(merged) * smoothing**2 / 2))
                for i in range(2)
            ]
            verts = np.column_stack(cols)
        else:
            verts = CubicSpline(s, closed, bc_type="periodic", axis=0)(t)
    poly = Polygon(verts)
    if not poly.is_valid:
        raise ValueError(
            "points: the spline through them crosses itself; try method='polar' or smoothing"
        )
    if method == "xy" and poly.exterior.is_ccw is False:
        verts = verts[::-1]
    # Drop consecutive duplicates (several clamped radii at the centroid).
    keep = np.ones(len(verts), dtype=bool)
    keep[1:] = np.any(np.abs(np.diff(verts, axis=0)) > 0, axis=1)
    return SplineOutline(vertices=verts[keep], centroid=c, points=merged, method=method)
