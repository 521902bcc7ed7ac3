"""Surfaces the planners sweep, and the geometry kernels on them.

A surface is any object with ``height_normal(xy) -> (h (N,), normals (N, 3))`` (``nan`` off the
tissue) and ``footprint`` (a shapely polygon), such as ``rmis.plant.surfaces.Surface`` or a
reconstructed surface; a point cloud with normals is wrapped by :class:`CloudSurface`. The probe
sweeps the *offset surface*: the tissue surface lowered by the indentation depth d along its
normals, so a target point ``o`` and its normal ``n`` come from the surface point ``q = o + d n``
above it (:func:`project_to_offset`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from scipy.spatial import cKDTree
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from rmis._validate import finite_array, frozen, integer, non_negative
from rmis.metrics import as_polygon

__all__ = ["CloudSurface", "as_surface", "closest_surface_points", "ok_runs", "project_to_offset"]


@dataclass(frozen=True, eq=False)
class CloudSurface:
    """A height field from surface points (N, 3) with unit outward normals (N, 3).

    ``height_normal(xy)`` blends the tangent planes of the ``k`` nearest points (in the top
    view, weights 1/d²): exact on a plane, and second-order accurate on a smooth surface. The
    footprint defaults to the convex hull of the points' top view; pass the real one for a
    non-convex surface.
    """

    points: np.ndarray
    normals: np.ndarray
    footprint: Any = None  # a shapely Polygon once built
    k: int = 8
    _tree: cKDTree = field(init=False, repr=False)

    def __post_init__(self) -> None:
        p = finite_array(self.points, "points", (None, 3))
        n = finite_array(self.normals, "normals", (len(p), 3))
        if len(p) < 3:
            raise ValueError(f"points: need at least 3 surface points, got {len(p)}")
        norm = np.linalg.norm(n, axis=1)
        if np.any(norm == 0):
            raise ValueError("normals: contains zero vectors")
        n = n / norm[:, None]
        if np.any(n[:, 2] <= 0):
            raise ValueError("normals: must point up out of the tissue (n_z > 0) everywhere")
        k = integer(self.k, "k", 1)
        fp = self.footprint
        if fp is None:
            fp = shapely.MultiPoint(p[:, :2]).convex_hull
            if not isinstance(fp, Polygon) or not fp.area > 0:
                raise ValueError("points: their top view is degenerate (collinear)")
        fp = orient(as_polygon(fp, "footprint"), 1.0)
        object.__setattr__(self, "points", frozen(p))
        object.__setattr__(self, "normals", frozen(n))
        object.__setattr__(self, "footprint", fp)
        object.__setattr__(self, "k", min(k, len(p)))
        object.__setattr__(self, "_tree", cKDTree(p[:, :2]))
        shapely.prepare(fp)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        x0, y0, x1, y1 = self.footprint.bounds
        return (x0, x1, y0, y1)

    def contains_xy(self, xy: Any) -> np.ndarray:
        a = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return shapely.intersects_xy(self.footprint, a[:, 0], a[:, 1])

    def height_normal(self, xy: Any) -> tuple[np.ndarray, np.ndarray]:
        a = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        ok = self.contains_xy(a) & np.isfinite(a).all(axis=1)
        h = np.full(len(a), np.nan)
        nrm = np.full((len(a), 3), np.nan)
        if ok.any():
            q = a[ok]
            d, idx = self._tree.query(q, k=self.k)
            d, idx = d.reshape(len(q), -1), idx.reshape(len(q), -1)
            eps = 1e-9 * (1.0 + float(np.ptp(self.points[:, :2])))
            w = 1.0 / (d + eps) ** 2
            p, n = self.points[idx], self.normals[idx]
            # Each neighbour's tangent plane, evaluated at the query point.
            dz = -(
                (q[:, None, 0] - p[..., 0]) * n[..., 0] + (q[:, None, 1] - p[..., 1]) * n[..., 1]
            )
            z = p[..., 2] + dz / n[..., 2]
            h[ok] = (w * z).sum(1) / w.sum(1)
            m = (w[..., None] * n).sum(1)
            nrm[ok] = m / np.linalg.norm(m, axis=1, keepdims=True)
        return h, nrm

    def height_normal_at(self, x: float, y: float) -> tuple[float, float, float, float]:
        h, n = self.height_normal([[x, y]])
        return (float(h[0]), float(n[0, 0]), float(n[0, 1]), float(n[0, 2]))


def as_surface(surface: Any, normals: Any, footprint: Any) -> tuple[Any, np.ndarray | None]:
    """The surface adaptor and, for a point cloud, its points (else ``None``)."""
    if hasattr(surface, "height_normal") and hasattr(surface, "footprint"):
        if normals is not None:
            raise ValueError("normals: only for a point cloud; a surface object has its own")
        if footprint is not None:
            raise ValueError("footprint: only for a point cloud; a surface object has its own")
        return surface, (surface.points if isinstance(surface, CloudSurface) else None)
    if normals is None:
        raise ValueError(
            "surface: must have height_normal() and footprint, or be (N, 3) points with normals="
        )
    cloud = CloudSurface(surface, normals, footprint)
    return cloud, cloud.points


def _height_normal(surface: Any, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``surface.height_normal`` asked only about finite points (not every surface takes
    ``nan`` input); the other rows come back ``nan``."""
    ok = np.isfinite(xy).all(axis=1)
    h = np.full(len(xy), np.nan)
    n = np.full((len(xy), 3), np.nan)
    if ok.any():
        h[ok], n[ok] = surface.height_normal(xy[ok])
    return h, n


def closest_surface_points(
    surface: Any, q: np.ndarray, iters: int = 50
) -> tuple[np.ndarray, np.ndarray]:
    """Closest surface points to points q (N, 3) near the surface, and their normals.

    Fixed point of p_xy = q_xy − ((q − p) · n(p)) n_xy(p): at it, q − p is along the normal,
    which is what projecting along the normal means. The error shrinks by about |q − p| times
    the curvature per iteration, so a point within millimetres of tissue with centimetres of
    curvature radius converges in a handful of steps. Points whose projection leaves the
    footprint come back ``nan``.
    """
    pxy = q[:, :2].copy()
    for _ in range(iters):
        h, n = _height_normal(surface, pxy)
        s = np.einsum("ij,ij->i", q - np.column_stack([pxy, h]), n)
        new = q[:, :2] - s[:, None] * n[:, :2]
        with np.errstate(invalid="ignore"):
            delta = np.abs(new - pxy).max(axis=1)
        pxy = new
        ok = np.isfinite(delta)
        if not ok.any() or delta[ok].max() <= 1e-13:
            break
    h, n = _height_normal(surface, pxy)
    return np.column_stack([pxy, h]), n


def project_to_offset(
    surface: Any, points: Any, depth: float = 3e-3, along_normal: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project points (N, 3) onto the offset surface at ``depth`` below ``surface``.

    ``along_normal=True``: through the closest surface point (so along its normal);
    ``False``: the surface point vertically above or below each point's top view.
    Returns ``(targets (N, 3), normals (N, 3), ok (N,))``; rows off the tissue are ``nan`` and
    ``ok`` false.
    """
    d = non_negative(depth, "depth")
    q = finite_array(points, "points", (None, 3))
    surf, _ = as_surface(surface, None, None)
    if along_normal:
        s, n = closest_surface_points(surf, q)
    else:
        h, n = surf.height_normal(q[:, :2])
        s = np.column_stack([q[:, :2], h])
    ok = np.isfinite(s).all(axis=1) & np.isfinite(n).all(axis=1)
    return s - d * n, n, ok


def ok_runs(ok: np.ndarray) -> list[slice]:
    """Maximal runs of consecutive True of length >= 2."""
    out, start = [], None
    for i, v in enumerate(np.append(ok, False)):
        if v and start is None:
            start = i
        elif not v and start is not None:
            if i - start >= 2:
                out.append(slice(start, i))
            start = None
    return out
