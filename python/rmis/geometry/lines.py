"""Parallel lines across a top-view region: the layout every raster of the project shares.

A raster is a family of parallel lines in the (x, y) plane: ``direction`` at ``angle`` from +x,
one line every ``spacing`` along ``normal`` (the direction turned +90°). Each line is the centre
of a band ``spacing`` wide; :meth:`ParallelLines.band` says which band a point lies in. The
lines sit in one of two ways across the region's width (its extent along ``normal``):

* centred (``first=None``): as many whole bands as fit, the set centred, any remainder split
  between both sides (the FM-1 palpation raster);
* from an edge (``first=f``): the first line ``f`` inside the region's lower edge, then one
  every ``spacing`` up to its upper edge (the operator's surface sweep starts on the edge).

Coordinates along a line are ``u`` (along ``direction``), across are ``v`` (along ``normal``);
:meth:`ParallelLines.points` maps them to (x, y). At ``angle = 0`` the map is exact (u is x,
v is y to the last bit), so rasters along x keep the coordinates their callers compute.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from rmis._validate import finite_array, frozen, integer, non_negative, number, positive

__all__ = ["ParallelLines", "parallel_lines", "sample_count"]

# Lines this close past the region's upper edge (m) still count as on it: an edge that is a
# whole number of spacings away must not be lost to rounding.
_EDGE_TOL = 1e-12
# Relative slack on counts: a width or length within 1e-9 of a whole number of spacings or
# steps does not gain (or lose) one for the rounding.
_COUNT_TOL = 1e-9


def sample_count(length: float, step: float) -> int:
    """Samples (ends included, at least 2) that cover ``length`` at most ``step`` apart, give
    or take the 1e-9 rounding slack."""
    length = non_negative(length, "length")
    step = positive(step, "step")
    return max(math.ceil(length / step - _COUNT_TOL), 1) + 1


@dataclass(frozen=True)
class ParallelLines:
    """Parallel lines across ``region``; build with :func:`parallel_lines`.

    ``offsets`` (K,): each line's ``v``. ``start``: the ``v`` of the lower edge of the first
    line's band. ``extent`` and ``across``: the region's ranges of ``u`` and ``v``. ``region``:
    the region after the margin (prepared for fast point queries).
    """

    region: Polygon | MultiPolygon
    angle: float
    spacing: float
    direction: np.ndarray
    normal: np.ndarray
    offsets: np.ndarray
    start: float
    extent: tuple[float, float]
    across: tuple[float, float]

    def __len__(self) -> int:
        return len(self.offsets)

    def points(self, u: Any, v: Any) -> np.ndarray:
        """(x, y) of line coordinates ``u`` and ``v`` (broadcast together): shape (..., 2)."""
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        return u[..., None] * self.direction + v[..., None] * self.normal

    def band(self, xy: Any) -> np.ndarray:
        """Index of the band each point (N, 2) lies in (outside ``0 .. K-1`` past either end)."""
        # No copy: a strided view keeps the same product as the caller's own arithmetic.
        p = np.asarray(xy, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2:
            raise ValueError(f"xy: must have shape (N, 2), got {p.shape}")
        return np.floor((p @ self.normal - self.start) / self.spacing).astype(np.int64)

    def band_rows(self, rows: int) -> np.ndarray:
        """``v`` of ``rows`` rows evenly inside each band, (K, rows): a band's rows average to
        its centre line, so points sampled on them fit back onto it."""
        rows = integer(rows, "rows", 1)
        return self.start + self.spacing * (
            np.arange(len(self))[:, None] + (np.arange(rows)[None, :] + 0.5) / rows
        )

    def spans(self, k: int) -> np.ndarray:
        """The intervals of ``u`` where line ``k`` lies in the region, (S, 2), in order along
        ``direction``; none (0, 2) where the line misses it, several where a non-convex region
        cuts it. The region's boundary counts as inside."""
        k = integer(k, "k", 0)
        if k >= len(self):
            raise ValueError(f"k: must be < {len(self)} (the number of lines), got {k}")
        u_lo, u_hi = self.extent
        pad = self.spacing + (u_hi - u_lo)  # the line reaches past the region at both ends
        # A line set from an edge may overshoot the far edge by rounding: it is on the edge.
        v = min(max(float(self.offsets[k]), self.across[0]), self.across[1])
        ends = self.points(np.array([u_lo - pad, u_hi + pad]), v)
        cut = shapely.intersection(self.region, shapely.linestrings(ends))
        pieces = sorted(
            (float(u.min()), float(u.max()))
            for part in shapely.get_parts(cut)
            if part.geom_type == "LineString" and part.length > 0
            for u in [shapely.get_coordinates(part) @ self.direction]
        )
        merged: list[list[float]] = []
        for u0, u1 in pieces:  # pieces that touch (at a vertex on the line) are one span
            if merged and u0 <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], u1)
            else:
                merged.append([u0, u1])
        return np.array(merged, dtype=np.float64).reshape(-1, 2)

    def segments(self, k: int) -> np.ndarray:
        """The pieces of line ``k`` inside the region as (x, y) end points, (S, 2, 2)."""
        return self.points(self.spans(k), self.offsets[k])

    def samples(self, k: int, step: float) -> list[np.ndarray]:
        """Points (M, 2) along each piece of line ``k`` (see :meth:`spans`), evenly spaced at
        most ``step`` apart, both ends included, in order along ``direction``."""
        step = positive(step, "step")
        v = self.offsets[k]
        return [
            self.points(np.linspace(u0, u1, sample_count(u1 - u0, step)), v)
            for u0, u1 in self.spans(k)
        ]


def _as_region(region: Any) -> Polygon | MultiPolygon:
    if isinstance(region, BaseGeometry):
        if not isinstance(region, Polygon | MultiPolygon):
            raise ValueError(f"region: must be a polygon, got a {region.geom_type}")
        poly = region
    else:
        poly = Polygon(finite_array(region, "region", (None, 2)))
    if not poly.is_valid:
        raise ValueError(f"region: must be a valid polygon ({shapely.is_valid_reason(poly)})")
    if poly.is_empty or not poly.area > 0:
        raise ValueError("region: must have an area")
    return poly


def parallel_lines(
    region: Any,
    spacing: float,
    *,
    angle: float = 0.0,
    margin: float = 0.0,
    first: float | None = None,
) -> ParallelLines:
    """Lines ``spacing`` apart at ``angle`` (rad from +x) across ``region`` (a shapely
    polygon or multipolygon, or (N, 2) vertices; m) shrunk by ``margin``.

    ``first=None`` centres the set of whole bands; ``first=f`` puts the first line ``f``
    inside the lower edge (see the module's notes). The centred set has at least one line; a
    set from an edge has none when ``first`` is past the region's width.
    """
    poly = _as_region(region)
    spacing = positive(spacing, "spacing")
    angle = number(angle, "angle")
    margin = non_negative(margin, "margin")
    if first is not None:
        first = non_negative(first, "first")
    if margin:
        poly = poly.buffer(-margin)
        if poly.is_empty or not poly.area > 0:
            raise ValueError(f"margin: must leave part of the region, got {margin!r}")
    shapely.prepare(poly)
    u_dir = np.array([math.cos(angle), math.sin(angle)])
    v_dir = np.array([-u_dir[1], u_dir[0]])
    ring = shapely.get_coordinates(poly.boundary)
    u_ring, v_ring = ring @ u_dir, ring @ v_dir
    v_min, v_max = float(v_ring.min()), float(v_ring.max())
    if first is None:
        width = v_max - v_min
        count = max(1, math.floor(width / spacing + _COUNT_TOL))
        start = v_min + (width - count * spacing) / 2
        offsets = start + spacing * (np.arange(count) + 0.5)
    else:
        offsets = np.arange(v_min + first, v_max + _EDGE_TOL, spacing)
        start = v_min + first - spacing / 2
    return ParallelLines(
        region=poly,
        angle=angle,
        spacing=spacing,
        direction=frozen(u_dir),
        normal=frozen(v_dir),
        offsets=frozen(offsets),
        start=start,
        extent=(float(u_ring.min()), float(u_ring.max())),
        across=(v_min, v_max),
    )
