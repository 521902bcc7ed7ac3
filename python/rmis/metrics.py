"""Localisation metrics of the seed paper's Table I, on top-view outlines.

From the actual (ground-truth) and estimated outlines, as areas in the top view:

* TP: inside both; FP: inside the estimate only; FN: inside the actual outline only;
* TN: the rest of the reconstructed surface's top-view area (``region``), i.e. the region minus
  the union of both outlines;
* sensitivity = TP / (TP + FN), specificity = TN / (TN + FP), IoU = TP / (TP + FP + FN),
  error region = FP + FN (mm²), error percent = (FP + FN) / actual area × 100;
* Hausdorff distance (mm) between the two outlines' boundaries.

Outlines are shapely polygons or ``(N, 2)`` vertex arrays in metres (closed by a repeated vertex
or not). The metrics are reported in the units of ``result.json``: mm² and mm.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any, TypeAlias

import numpy as np
import shapely
from numpy.typing import ArrayLike
from scipy.optimize import linear_sum_assignment
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from rmis._validate import finite_array, is_number, non_negative, positive

__all__ = [
    "RESULT_KEYS",
    "Outline",
    "OutlineMetrics",
    "as_polygon",
    "hausdorff_distance",
    "match_outlines",
    "metrics_from_areas",
    "multi_outline_metrics",
    "outline_metrics",
]

#: An outline: a shapely (multi)polygon or an ``(N, 2)`` vertex array (m).
Outline: TypeAlias = Polygon | MultiPolygon | ArrayLike

MM2 = 1e6  # m² → mm²
MM = 1e3

#: The keys of a ``result.json`` ``metrics`` object, in order.
RESULT_KEYS = (
    "sensitivity",
    "specificity",
    "iou",
    "error_region_mm2",
    "error_percent",
    "hausdorff_mm",
)


@dataclass(frozen=True)
class OutlineMetrics:
    """Scores of an estimated outline against the actual one (areas in mm², lengths in mm).

    A ratio whose denominator is zero (e.g. sensitivity with no actual tumour) is ``nan``; the
    Hausdorff distance to an empty outline is ``inf``, and ``nan`` when only areas were given
    (:func:`metrics_from_areas`).
    """

    sensitivity: float
    specificity: float
    iou: float
    error_region_mm2: float
    error_percent: float
    hausdorff_mm: float
    tp_mm2: float
    fp_mm2: float
    fn_mm2: float
    tn_mm2: float
    actual_area_mm2: float
    estimated_area_mm2: float

    def to_dict(self, extended: bool = False) -> dict[str, float | None]:
        """The ``result.json`` ``metrics`` object; ``extended`` adds the four areas and both
        outline areas. Non-finite values become ``None`` (JSON has no NaN or infinity)."""
        d = asdict(self)
        keys = list(d) if extended else list(RESULT_KEYS)
        return {k: (float(d[k]) if math.isfinite(d[k]) else None) for k in keys}


def _ratio(num: float, den: float) -> float:
    return num / den if den > 0 else math.nan


def metrics_from_areas(
    tp: float, fp: float, fn: float, total: float, hausdorff: float = math.nan
) -> OutlineMetrics:
    """The metrics from the four areas' ingredients (m²): ``total`` is the reconstructed
    surface's top-view area, so TN = total − TP − FP − FN. ``hausdorff`` in m (optional)."""
    tp, fp, fn, total = (
        non_negative(v, name) for name, v in (("tp", tp), ("fp", fp), ("fn", fn), ("total", total))
    )
    tn = total - tp - fp - fn
    # Round-off of a union computed by shapely can make TN a hair negative; a real deficit cannot.
    if tn < -1e-9 * max(total, 1e-12):
        raise ValueError(
            f"total: the region's area ({total * MM2:.6g} mm²) is smaller than "
            f"TP + FP + FN ({(tp + fp + fn) * MM2:.6g} mm²)"
        )
    tn = max(tn, 0.0)
    actual = tp + fn
    return OutlineMetrics(
        sensitivity=_ratio(tp, tp + fn),
        specificity=_ratio(tn, tn + fp),
        iou=_ratio(tp, tp + fp + fn),
        error_region_mm2=(fp + fn) * MM2,
        error_percent=_ratio(fp + fn, actual) * 100.0,
        hausdorff_mm=float(hausdorff) * MM,
        tp_mm2=tp * MM2,
        fp_mm2=fp * MM2,
        fn_mm2=fn * MM2,
        tn_mm2=tn * MM2,
        actual_area_mm2=actual * MM2,
        estimated_area_mm2=(tp + fp) * MM2,
    )


def as_polygon(geom: Outline | BaseGeometry, name: str) -> Polygon | MultiPolygon:
    """A valid, non-empty polygon from a shapely (multi)polygon or an ``(N, 2)`` vertex array
    (m); anything else raises ``ValueError`` naming ``name``."""
    if isinstance(geom, BaseGeometry):
        if not isinstance(geom, Polygon | MultiPolygon):
            raise ValueError(f"{name}: must be a polygon, got a {geom.geom_type}")
        poly = geom
    else:
        xy = finite_array(geom, name, (None, 2))
        if len(xy) > 1 and np.array_equal(xy[0], xy[-1]):
            xy = xy[:-1]
        if len(xy) < 3:
            raise ValueError(f"{name}: a polygon needs at least 3 vertices, got {len(xy)}")
        poly = Polygon(xy)
    if poly.is_empty:
        raise ValueError(f"{name}: the polygon is empty")
    if not poly.is_valid:
        raise ValueError(f"{name}: invalid polygon ({shapely.is_valid_reason(poly)})")
    if not poly.area > 0:
        raise ValueError(f"{name}: the polygon has no area")
    return poly


def _region(region: Outline | float) -> tuple[BaseGeometry | None, float]:
    """``region``: a polygon / vertex array (the top view of the reconstructed surface) or its
    area as a number (m²)."""
    if is_number(region):
        return None, positive(region, "region")
    poly = as_polygon(region, "region")
    return poly, float(poly.area)


def _boundary_points(geom: BaseGeometry, spacing: float) -> np.ndarray:
    return shapely.get_coordinates(shapely.segmentize(geom.boundary, spacing))


def hausdorff_distance(a: Outline, b: Outline, tolerance: float = 1e-5) -> float:
    """Hausdorff distance (m) between the boundaries of outlines ``a`` and ``b``.

    Each boundary is sampled every ``tolerance`` and the distances taken exactly to the other
    boundary's segments, so the result is low by at most ``tolerance`` / 2 (the distance to a
    curve changes by at most the step between samples). Shapely's own ``hausdorff_distance``
    measures vertex to vertex, which on two squares of few vertices can be off by their edge
    length.
    """
    tolerance = positive(tolerance, "tolerance")
    pa, pb = as_polygon(a, "a"), as_polygon(b, "b")
    ba, bb = pa.boundary, pb.boundary
    d_ab = shapely.distance(shapely.points(_boundary_points(pa, tolerance)), bb)
    d_ba = shapely.distance(shapely.points(_boundary_points(pb, tolerance)), ba)
    return float(max(d_ab.max(), d_ba.max()))


def _score(
    actual: BaseGeometry, estimated: BaseGeometry, region: Outline | float
) -> OutlineMetrics:
    area_poly, total = _region(region)
    tp = actual.intersection(estimated).area
    fp = estimated.difference(actual).area
    fn = actual.difference(estimated).area
    if area_poly is not None:
        tn = area_poly.difference(actual.union(estimated)).area
        total = tn + tp + fp + fn
    if actual.is_empty or estimated.is_empty:
        h = math.inf if not (actual.is_empty and estimated.is_empty) else math.nan
    else:
        h = hausdorff_distance(actual, estimated)
    return metrics_from_areas(tp, fp, fn, total, h)


def outline_metrics(actual: Outline, estimated: Outline, region: Outline | float) -> OutlineMetrics:
    """Scores of one estimated outline against one actual outline.

    ``region`` is the reconstructed surface's top view: a polygon (TN is its area outside both
    outlines) or its area in m² (TN = area − TP − FP − FN).
    """
    return _score(as_polygon(actual, "actual"), as_polygon(estimated, "estimated"), region)


def _union(outlines: Any, name: str) -> BaseGeometry:
    if isinstance(outlines, BaseGeometry) or (
        isinstance(outlines, np.ndarray) and outlines.ndim == 2
    ):
        raise ValueError(f"{name}: must be a sequence of outlines, got a single outline")
    polys = [as_polygon(o, f"{name}[{i}]") for i, o in enumerate(outlines)]
    return shapely.union_all(polys) if polys else Polygon()


def multi_outline_metrics(
    actual: Sequence[Outline], estimated: Sequence[Outline], region: Outline | float
) -> OutlineMetrics:
    """Scores of all tumours together: the union of the estimated outlines against the union of
    the actual ones (either sequence may be empty: a run that finds nothing still scores)."""
    return _score(_union(actual, "actual"), _union(estimated, "estimated"), region)


def match_outlines(
    actual: Sequence[Outline], estimated: Sequence[Outline]
) -> list[tuple[int, int]]:
    """Pairs ``(i_actual, j_estimated)`` that maximise the total IoU (Hungarian assignment);
    pairs that do not overlap at all are left unmatched."""
    pa = [as_polygon(o, f"actual[{i}]") for i, o in enumerate(actual)]
    pe = [as_polygon(o, f"estimated[{j}]") for j, o in enumerate(estimated)]
    if not pa or not pe:
        return []
    iou = np.zeros((len(pa), len(pe)))
    for i, a in enumerate(pa):
        for j, e in enumerate(pe):
            inter = a.intersection(e).area
            if inter > 0:
                iou[i, j] = inter / a.union(e).area
    rows, cols = linear_sum_assignment(-iou)
    return [(int(i), int(j)) for i, j in zip(rows, cols, strict=True) if iou[i, j] > 0]
