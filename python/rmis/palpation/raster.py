"""FM-1: the raster of sweep paths over a region of interest (the seed paper's rule).

Strips at a regular interval across the region; the surface points inside each strip are
fitted with a least-squares regression line; evenly spaced points on it, projected onto the
offset surface along the surface normals, form one path; strips are swept boustrophedon.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from rmis._validate import choice, finite_array, non_negative, number, positive
from rmis.geometry.lines import parallel_lines, sample_count
from rmis.metrics import as_polygon

from .plan import SweepPath, SweepPlan, plan_with_moves
from .surface import as_surface, closest_surface_points, ok_runs

__all__ = ["LINE_FITS", "raster_paths", "regression_line"]

#: ``"ols"``: ordinary least squares of (v, z) on the along-strip coordinate u (the seed paper's
#: regression line). ``"pca"``: the principal axis of the strip's points (total least squares).
LINE_FITS = ("ols", "pca")


def regression_line(
    points: Any, along: Any = None, method: str = "ols"
) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares line through points (N, 3): ``(point (3,), unit direction (3,))``.

    ``method="ols"`` regresses (v, z) on u = xy · ``along`` (a top-view direction, default +x;
    v is the perpendicular coordinate): the paper's regression line, which for points on any
    plane lies exactly in that plane. ``"pca"`` takes the points' principal axis. The point is
    the line's foot at the points' mean u; the direction has a positive component along
    ``along``.
    """
    method = choice(method, "method", LINE_FITS)
    p = finite_array(points, "points", (None, 3))
    u_dir = _unit2(along if along is not None else (1.0, 0.0), "along")
    v_dir = np.array([-u_dir[1], u_dir[0]])
    u = p[:, :2] @ u_dir
    if len(p) < 2 or np.ptp(u) <= 1e-12 * (1 + np.abs(u).max()):
        raise ValueError("points: need at least 2 points spread along the line's direction")
    if method == "pca":
        c = p.mean(axis=0)
        _, _, vt = np.linalg.svd(p - c, full_matrices=False)
        d = vt[0]
    else:
        v = p[:, :2] @ v_dir
        a = np.column_stack([np.ones_like(u), u - u.mean()])
        (v0, bv), (z0, bz) = np.linalg.lstsq(a, np.column_stack([v, p[:, 2]]), rcond=None)[0].T
        c = np.array([*(u.mean() * u_dir + v0 * v_dir), z0])
        d = np.array([*(u_dir + bv * v_dir), bz])
    d = d / np.linalg.norm(d)
    if d[:2] @ u_dir < 0:
        d = -d
    return c, d


def _unit2(v: Any, name: str) -> np.ndarray:
    a = finite_array(v, name, (2,))
    n = np.linalg.norm(a)
    if n == 0:
        raise ValueError(f"{name}: must be a non-zero direction")
    return a / n


def _footprint(surface: Any) -> Any:
    fp = as_polygon(surface.footprint, "surface.footprint")
    return orient(fp, 1.0) if isinstance(fp, Polygon) else fp  # a MultiPolygon is kept


def raster_paths(
    surface: Any,
    *,
    normals: Any = None,
    footprint: Any = None,
    depth: float = 3e-3,
    spacing: float = 2e-3,
    step: float = 0.5e-3,
    margin: float = 2e-3,
    roi: Any = None,
    angle: float = 0.0,
    clearance: float = 5e-3,
    sample_pitch: float | None = None,
    line_fit: str = "ols",
) -> SweepPlan:
    """The FM-1 raster over the region of interest.

    Parameters
    ----------
    surface : a surface object (``height_normal``, ``footprint``), or surface points (N, 3)
        with ``normals`` (N, 3) (and optionally their ``footprint``).
    depth : indentation below the surface along the normal (m).
    spacing : strip width, i.e. the distance between neighbouring paths (m).
    step : distance between consecutive points on a regression line (m).
    margin : the default region of interest is the footprint shrunk by this much (m).
    roi : region of interest (polygon or (N, 2) vertices, m); clipped to the footprint.
    angle : sweep direction in the top view (rad from +x); strips run along it.
    clearance : height above the surface of the moves between paths (m).
    sample_pitch : a surface object is sampled on this pitch (m) for the strips' surface points
        (default ``min(step, spacing / 4)``); a point cloud's own points are used.
    line_fit : :data:`LINE_FITS`.

    The strips tile the region's extent across the sweep direction, centred (any remainder is
    split between both sides); each strip's line spans the extent of its surface points, and
    where a line crosses out of a non-convex region it is split into several paths. Paths
    alternate direction strip by strip (boustrophedon).
    """
    depth = non_negative(depth, "depth")
    spacing = positive(spacing, "spacing")
    step = positive(step, "step")
    margin = non_negative(margin, "margin")
    angle = number(angle, "angle")
    clearance = non_negative(clearance, "clearance")
    line_fit = choice(line_fit, "line_fit", LINE_FITS)
    pitch = positive(sample_pitch, "sample_pitch") if sample_pitch is not None else None
    surf, cloud = as_surface(surface, normals, footprint)
    fp = _footprint(surf)
    if roi is None:
        lines = parallel_lines(fp, spacing, angle=angle, margin=margin)
    else:
        region = as_polygon(roi, "roi").intersection(fp)
        if region.is_empty or not region.area > 0:
            raise ValueError("roi: must overlap the footprint")
        lines = parallel_lines(region, spacing, angle=angle)
    region = lines.region
    u_dir = lines.direction

    if cloud is None:
        pitch = pitch if pitch is not None else min(step, spacing / 4)
        # Rows placed symmetrically inside each strip, so a strip's mean v is its centre line.
        v_rows = lines.band_rows(max(2, round(spacing / pitch)))
        us = np.arange(lines.extent[0], lines.extent[1] + pitch / 2, pitch)
        uu, vv = np.meshgrid(us, v_rows.ravel())
        xy = lines.points(uu.ravel(), vv.ravel())
        keep = shapely.intersects_xy(region, xy[:, 0], xy[:, 1])
        h, _ = surf.height_normal(xy[keep])
        pts = np.column_stack([xy[keep], h])
        pts = pts[np.isfinite(h)]
    else:
        keep = shapely.intersects_xy(region, cloud[:, 0], cloud[:, 1])
        pts = cloud[keep]
    strip = lines.band(pts[:, :2])

    paths: list[SweepPath] = []
    for k in range(len(lines)):
        sp = pts[strip == k]
        if len(sp) < 2 or np.ptp(sp[:, :2] @ u_dir) <= step:
            continue
        c, d = regression_line(sp, u_dir, line_fit)
        t = (sp - c) @ d
        t0, t1 = float(t.min()), float(t.max())
        line = c + np.linspace(t0, t1, sample_count(t1 - t0, step))[:, None] * d
        if k % 2:
            line = line[::-1]
        s, n = closest_surface_points(surf, line)
        ok = np.isfinite(s).all(1) & np.isfinite(n).all(1)
        ok[ok] = shapely.intersects_xy(region, s[ok, 0], s[ok, 1])
        axis = (d[:2] / np.linalg.norm(d[:2])) * (-1 if k % 2 else 1)
        for run in ok_runs(ok):
            paths.append(
                SweepPath(
                    points=s[run] - depth * n[run],
                    normals=n[run],
                    kind="raster",
                    index=len(paths),
                    depth=depth,
                    origin=s[run][0, :2],
                    axis=axis,
                )
            )
    settings = dict(
        depth=depth, spacing=spacing, step=step, margin=margin, angle=angle, line_fit=line_fit
    )
    return plan_with_moves(surf, paths, depth, clearance, settings)
