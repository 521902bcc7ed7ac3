"""Tumours buried in a phantom: ellipsoid, disc, extruded polygon and closed mesh.

A tumour here is pure geometry in the phantom frame plus its stiffness; the phantom loader works
out the vertical placement from the spec's ``depth`` (see :mod:`rmis.plant.phantom`). Queries:

* ``outline()``: the top-view silhouette as a counter-clockwise shapely polygon, the ground truth
  that localisation is scored against;
* ``contains(points (N, 3)) -> (N,)`` bool;
* ``column(xy (N, 2)) -> (z_top, z_bottom)``: the vertical extent over each top-view point, ``nan``
  where the vertical line misses the tumour (what a stress-bulb model integrates over);
* ``top_height(xy)`` is ``column(xy)[0]``; ``area`` is the outline polygon's area (m²), the
  same polygon the localisation metrics use (for ellipses and circles within 3e-5 of the exact
  area).

``contains`` is vectorised numpy (a bounding-box cull first), because the contact model builds
lookup tables over up to ~10⁶ points.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
import shapely
from numpy.typing import ArrayLike
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from rmis._validate import as_array, number, positive, vector
from rmis.geometry import TriangleMesh, VerticalRayCaster, top_view_outline
from rmis.plant.materials import Material

__all__ = ["Disc", "Ellipsoid", "ExtrudedPolygon", "MeshTumour", "Tumour"]

# The ellipse and circle outlines are polygons; 512 vertices keep their area within 0.003 % of
# the exact pi*a*b, far below any localisation error we measure.
OUTLINE_VERTICES = 512


def _xy(xy: ArrayLike) -> np.ndarray:
    a = np.asarray(xy, dtype=np.float64)
    if a.ndim == 1 and a.shape[0] in (2, 3):
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] < 2:
        raise ValueError(f"xy: expected shape (N, 2), got {np.shape(xy)}")
    return a[:, :2]


class Tumour(ABC):
    """Common API of the tumour shapes."""

    youngs_modulus: float
    material: Material | None
    shape: str = ""

    @abstractmethod
    def outline(self) -> Polygon: ...

    @abstractmethod
    def column(self, xy: ArrayLike) -> tuple[np.ndarray, np.ndarray]: ...

    @abstractmethod
    def bounds3d(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned box ``(lo (3,), hi (3,))`` enclosing the tumour."""

    def contains(self, points: ArrayLike) -> np.ndarray:
        """Whether each point ``(N, 3)`` (or a single point) lies inside the tumour."""
        p = as_array(np.atleast_2d(points), "points", 2, 3)
        out = np.zeros(len(p), dtype=bool)
        lo, hi = self.bounds3d()
        m = np.all((p >= lo) & (p <= hi), axis=1)
        if m.any():
            out[m] = self._contains(p[m])
        return out

    def _contains(self, p: np.ndarray) -> np.ndarray:
        top, bot = self.column(p[:, :2])
        with np.errstate(invalid="ignore"):
            return (p[:, 2] <= top) & (p[:, 2] >= bot)

    def top_height(self, xy: ArrayLike) -> np.ndarray:
        return self.column(xy)[0]

    @property
    def area(self) -> float:
        return float(self.outline().area)


def _check_modulus(self: Ellipsoid | Disc | ExtrudedPolygon | MeshTumour) -> None:
    object.__setattr__(self, "youngs_modulus", positive(self.youngs_modulus, "youngs_modulus"))
    if self.material is not None and not isinstance(self.material, Material):
        raise ValueError(f"material: expected a Material, got {type(self.material).__name__}")


@dataclass(frozen=True)
class Ellipsoid(Tumour):
    """Ellipsoid with semi-axes ``radii = (rx, ry, rz)``, rotated by ``angle`` (rad) about z."""

    center: tuple[float, float, float]
    radii: tuple[float, float, float]
    youngs_modulus: float
    angle: float = 0.0
    material: Material | None = None
    shape: str = field(default="ellipsoid", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", vector(self.center, "center", 3))
        object.__setattr__(self, "radii", vector(self.radii, "radii", 3, positive=True))
        object.__setattr__(self, "angle", number(self.angle, "angle"))
        _check_modulus(self)

    def _local(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ca, sa = math.cos(self.angle), math.sin(self.angle)
        dx = xy[:, 0] - self.center[0]
        dy = xy[:, 1] - self.center[1]
        return (ca * dx + sa * dy) / self.radii[0], (-sa * dx + ca * dy) / self.radii[1]

    def outline(self) -> Polygon:
        t = np.linspace(0.0, 2 * math.pi, OUTLINE_VERTICES, endpoint=False)
        u, v = self.radii[0] * np.cos(t), self.radii[1] * np.sin(t)
        ca, sa = math.cos(self.angle), math.sin(self.angle)
        x = self.center[0] + ca * u - sa * v
        y = self.center[1] + sa * u + ca * v
        return orient(Polygon(np.column_stack([x, y])), 1.0)

    def column(self, xy: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        u, v = self._local(_xy(xy))
        s2 = 1.0 - u * u - v * v
        with np.errstate(invalid="ignore"):
            s = np.where(s2 >= 0, np.sqrt(s2), np.nan)
        return self.center[2] + self.radii[2] * s, self.center[2] - self.radii[2] * s

    def _contains(self, p: np.ndarray) -> np.ndarray:
        u, v = self._local(p[:, :2])
        w = (p[:, 2] - self.center[2]) / self.radii[2]
        return u * u + v * v + w * w <= 1.0

    def bounds3d(self) -> tuple[np.ndarray, np.ndarray]:
        # The rotated ellipse's exact top-view half-extents.
        ca, sa = math.cos(self.angle), math.sin(self.angle)
        a, b = self.radii[0], self.radii[1]
        ex = math.hypot(a * ca, b * sa)
        ey = math.hypot(a * sa, b * ca)
        c = np.asarray(self.center)
        e = np.array([ex, ey, self.radii[2]])
        return c - e, c + e


@dataclass(frozen=True)
class Disc(Tumour):
    """A vertical circular cylinder: ``center`` (x, y), ``radius``, flat top at ``z_top``."""

    center: tuple[float, float]
    radius: float
    z_top: float
    height: float
    youngs_modulus: float
    material: Material | None = None
    shape: str = field(default="disc", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", vector(self.center, "center", 2))
        object.__setattr__(self, "radius", positive(self.radius, "radius"))
        object.__setattr__(self, "height", positive(self.height, "height"))
        object.__setattr__(self, "z_top", number(self.z_top, "z_top"))
        _check_modulus(self)

    def outline(self) -> Polygon:
        t = np.linspace(0.0, 2 * math.pi, OUTLINE_VERTICES, endpoint=False)
        x = self.center[0] + self.radius * np.cos(t)
        y = self.center[1] + self.radius * np.sin(t)
        return orient(Polygon(np.column_stack([x, y])), 1.0)

    def column(self, xy: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        a = _xy(xy)
        r2 = (a[:, 0] - self.center[0]) ** 2 + (a[:, 1] - self.center[1]) ** 2
        inside = r2 <= self.radius**2
        top = np.where(inside, self.z_top, np.nan)
        return top, top - self.height

    def bounds3d(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.array(
            [self.center[0] - self.radius, self.center[1] - self.radius, self.z_top - self.height]
        )
        hi = np.array([self.center[0] + self.radius, self.center[1] + self.radius, self.z_top])
        return lo, hi


@dataclass(frozen=True, eq=False)
class ExtrudedPolygon(Tumour):
    """A simple polygon ``(M, 2)`` extruded vertically from ``z_top`` down by ``height``."""

    polygon: np.ndarray
    z_top: float
    height: float
    youngs_modulus: float
    material: Material | None = None
    shape: str = field(default="extruded_polygon", init=False)
    _poly: Polygon = field(init=False, repr=False)

    def __post_init__(self) -> None:
        try:
            v = np.asarray(self.polygon, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError("polygon: expected a list of [x, y] vertices") from None
        if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3:
            raise ValueError(f"polygon: expected at least 3 [x, y] vertices, got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError("polygon: contains NaN or inf")
        if np.allclose(v[0], v[-1]):
            v = v[:-1]  # a repeated closing vertex adds nothing
        poly = Polygon(v)
        if not poly.is_valid:
            raise ValueError(
                f"polygon: not a simple polygon ({shapely.is_valid_reason(poly)}); "
                "vertices must go around once without crossing"
            )
        if poly.area <= 0:
            raise ValueError("polygon: has zero area")
        poly = orient(poly, 1.0)
        v = np.asarray(poly.exterior.coords)[:-1].copy()
        v.setflags(write=False)
        object.__setattr__(self, "polygon", v)
        object.__setattr__(self, "_poly", poly)
        shapely.prepare(poly)
        object.__setattr__(self, "height", positive(self.height, "height"))
        object.__setattr__(self, "z_top", number(self.z_top, "z_top"))
        _check_modulus(self)

    def outline(self) -> Polygon:
        return self._poly

    @property
    def area(self) -> float:
        return float(self._poly.area)

    def _inside_xy(self, a: np.ndarray) -> np.ndarray:
        xmin, ymin, xmax, ymax = self._poly.bounds
        m = (a[:, 0] >= xmin) & (a[:, 0] <= xmax) & (a[:, 1] >= ymin) & (a[:, 1] <= ymax)
        out = np.zeros(len(a), dtype=bool)
        if m.any():
            # contains_xy excludes the boundary; intersects_xy matches the other shapes' <=.
            out[m] = shapely.intersects_xy(self._poly, a[m, 0], a[m, 1])
        return out

    def column(self, xy: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        inside = self._inside_xy(_xy(xy))
        top = np.where(inside, self.z_top, np.nan)
        return top, top - self.height

    def bounds3d(self) -> tuple[np.ndarray, np.ndarray]:
        xmin, ymin, xmax, ymax = self._poly.bounds
        return (
            np.array([xmin, ymin, self.z_top - self.height]),
            np.array([xmax, ymax, self.z_top]),
        )


@dataclass(frozen=True, eq=False)
class MeshTumour(Tumour):
    """A tumour bounded by a closed triangle mesh in the phantom frame.

    ``contains`` applies the even-odd rule along a vertical ray (crossings closer than 1e-9 of
    the mesh size merge, so duplicated faces, as in the SciKit-Surgery kidney tumours, count
    once). The mesh must have no boundary edges: through a hole the rule has no answer.
    The outline is the union of the projected triangles, simplified by 1 µm.
    """

    mesh: TriangleMesh
    youngs_modulus: float
    material: Material | None = None
    shape: str = field(default="mesh", init=False)
    _caster: VerticalRayCaster = field(init=False, repr=False)
    _outline: Polygon = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.mesh, TriangleMesh):
            raise ValueError(f"mesh: expected a TriangleMesh, got {type(self.mesh).__name__}")
        mesh = self.mesh.compacted()
        if mesh.n_faces < 4:
            raise ValueError(f"mesh: a tumour needs a closed surface, got {mesh.n_faces} faces")
        holes = mesh.boundary_edge_count()
        if holes:
            raise ValueError(
                f"mesh: not closed ({holes} boundary edges); a tumour needs a closed surface"
            )
        object.__setattr__(self, "mesh", mesh)
        _check_modulus(self)
        object.__setattr__(self, "_caster", VerticalRayCaster(mesh))
        object.__setattr__(self, "_outline", top_view_outline(mesh, simplify=1e-6))

    def outline(self) -> Polygon:
        return self._outline

    def column(self, xy: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        return self._caster.top_bottom(_xy(xy))

    def _contains(self, p: np.ndarray) -> np.ndarray:
        return self._caster.inside(p)

    def bounds3d(self) -> tuple[np.ndarray, np.ndarray]:
        return self.mesh.bounds()
