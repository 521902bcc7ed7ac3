"""Built-in phantoms at the seed paper's scale; they need no files, so a fresh clone runs them.

* ``planar``: a 40 × 40 mm plane, 15 mm of tissue, one flat elliptical tumour (an extruded
  ellipse 17 × 12.8 mm, 3 mm thick) of 170.9 mm² whose top lies 2.5 mm down.
* ``curved``: a 50 × 60 mm patch of a cylinder of radius 60 mm (axis y) with an elliptical plate
  that follows the surface 2 mm under it (112.3 mm²), a disc (113.1 mm²) and an irregular
  extruded hexagon (175.3 mm²): 400.7 mm².
* ``kidney``: a procedurally generated kidney 110 mm long and 60 mm wide with a hilum notch,
  seeded surface lumps and one irregular (smooth random polygon) tumour of 100.0 mm².

Every tumour has walls (a flat shape a few millimetres thick), like the seed paper's cast
silicone inclusions: an ellipsoid thins to nothing at its silhouette, which palpation at 3 mm
cannot feel (``examples/phantoms/planar-ellipsoid.yaml`` keeps one; docs/localize.md measures
it). Tissue 30 kPa and tumours 60 kPa, the seed paper's stated moduli; swapping in the fitted
Ecoflex presets is one spec line (``material: ecoflex-0030-50T``). The specs are plain dicts
(:func:`builtin_spec`) that go through the same validation as a user's file;
:func:`rmis.plant.phantom.load_builtin` builds them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from shapely.geometry import Polygon

from rmis._validate import non_negative, positive
from rmis.geometry import TriangleMesh
from rmis.plant.surfaces import Cylinder

__all__ = [
    "builtin_spec",
    "conformal_plate_mesh",
    "ellipse_polygon",
    "kidney_mesh",
    "list_builtin",
    "smooth_random_polygon",
]

_TISSUE = {"youngs_modulus": 30.0e3, "poisson_ratio": 0.49, "friction": 0.3}
_TUMOUR_E = 60.0e3
_SENSOR = {"noise_std": 0.003, "rate_hz": 500.0}

# The kidney's seed is part of its definition: changing it changes the built-in phantom.
KIDNEY_SEED = 20240611
KIDNEY_LENGTH = 0.110
KIDNEY_WIDTH = 0.060
KIDNEY_HEIGHT = 0.020
KIDNEY_TUMOUR_AREA = 100e-6
KIDNEY_BEND = 5.0  # 1/m: the poles rise 15 mm relative to the middle


def list_builtin() -> list[str]:
    """Names accepted by ``load_phantom``."""
    return ["planar", "curved", "kidney"]


def smooth_random_polygon(
    rng: np.random.Generator | int,
    area: float,
    center: Any = (0.0, 0.0),
    roughness: float = 0.12,
    harmonics: int = 4,
    n: int = 128,
) -> np.ndarray:
    """A blob: radius ``1 + sum_k a_k cos(k t + p_k)`` over harmonics 2..``harmonics``, with
    ``a_k ~ roughness / k`` in magnitude and random phases, rescaled to exactly ``area`` (m²).

    While ``roughness * (1/2 + ... + 1/harmonics) < 1`` the radius stays positive, so the
    polygon is simple (star-shaped about ``center``). Returns ``(n, 2)`` counter-clockwise
    vertices.
    """
    rng = np.random.default_rng(rng)
    area = positive(area, "area")
    roughness = non_negative(roughness, "roughness")
    if roughness * sum(1.0 / k for k in range(2, harmonics + 1)) >= 1.0:
        raise ValueError(f"roughness: must keep the radius positive, got {roughness}")
    t = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    r = np.ones(n)
    for k in range(2, harmonics + 1):
        amp = roughness / k * rng.uniform(0.5, 1.0)
        r += amp * np.cos(k * t + rng.uniform(0.0, 2 * math.pi))
    pts = np.column_stack([r * np.cos(t), r * np.sin(t)])
    pts *= math.sqrt(area / Polygon(pts).area)
    return pts + np.asarray(center, dtype=np.float64)


def ellipse_polygon(center: Any, radii: Any, angle: float = 0.0, n: int = 512) -> np.ndarray:
    """(n, 2) counter-clockwise vertices of an ellipse with semi-axes ``radii`` (m), its first
    axis turned ``angle`` (rad) from +x; scaled so that the polygon's area is exactly pi a b."""
    a, b = (float(r) for r in radii)
    t = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    x, y = a * np.cos(t), b * np.sin(t)
    x, y = x * math.cos(angle) - y * math.sin(angle), x * math.sin(angle) + y * math.cos(angle)
    pts = np.column_stack([x, y])
    pts *= math.sqrt(math.pi * a * b / Polygon(pts).area)
    return pts + np.asarray(center, dtype=np.float64)


def conformal_plate_mesh(
    height_fn: Callable[[np.ndarray], np.ndarray],
    polygon: Any,
    depth: float,
    thickness: float,
    rings: int = 8,
) -> TriangleMesh:
    """A closed plate under a curved surface: its top follows the surface ``depth`` below it,
    its bottom ``thickness`` lower, its walls vertical along ``polygon`` (the top-view outline,
    (n, 2), star-shaped about its centroid). ``height_fn(xy (N, 2)) -> (N,)`` is the surface
    height. A flat cast inclusion laid in a curved mould, with the same cover everywhere.
    """
    rim = np.asarray(polygon, dtype=np.float64)
    c = np.array(Polygon(rim).centroid.coords[0])
    n = len(rim)
    # Rings of the top/bottom grids, from the centre (one vertex) out to the rim.
    f = np.linspace(0.0, 1.0, rings + 1)[1:]
    xy = np.vstack([c[None, :], (c + f[:, None, None] * (rim - c)[None, :, :]).reshape(-1, 2)])
    top = np.asarray(height_fn(xy), dtype=np.float64) - depth
    verts = np.vstack([np.column_stack([xy, top]), np.column_stack([xy, top - thickness])])
    m = len(xy)
    idx = 1 + np.arange(rings * n).reshape(rings, n)
    nxt = np.roll(np.arange(n), -1)
    tri = [np.column_stack([np.zeros(n, dtype=np.int64), idx[0], idx[0, nxt]])]
    a, b, a2, b2 = idx[:-1], idx[1:], idx[:-1][:, nxt], idx[1:][:, nxt]
    tri += [np.stack([a, b, b2], -1).reshape(-1, 3), np.stack([a, b2, a2], -1).reshape(-1, 3)]
    top_faces = np.concatenate(tri)
    bottom_faces = top_faces[:, ::-1] + m
    r0, r1 = idx[-1], idx[-1][nxt]  # the rim ring, top side; + m on the bottom
    walls = np.concatenate(
        [np.column_stack([r0, r0 + m, r1 + m]), np.column_stack([r0, r1 + m, r1])]
    )
    return TriangleMesh(verts, np.concatenate([top_faces, bottom_faces, walls]))


def _kidney_boundary_radius(theta: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Polar radius of the kidney outline about its centre: an ellipse with a hilum notch on
    the +y side and a few low-order seeded wobbles."""
    a, b = KIDNEY_LENGTH / 2, KIDNEY_WIDTH / 2
    r = a * b / np.sqrt((b * np.cos(theta)) ** 2 + (a * np.sin(theta)) ** 2)
    # The hilum: a smooth dent centred on +y, 15 % of the half-width deep.
    dphi = np.angle(np.exp(1j * (theta - math.pi / 2)))
    r = r * (1.0 - 0.15 * np.exp(-((dphi / 0.5) ** 2)))
    for k in (2, 3, 5):
        r = r * (
            1.0 + 0.015 * rng.uniform(0.5, 1.0) * np.cos(k * theta + rng.uniform(0, 2 * np.pi))
        )
    return r


def kidney_mesh(seed: int = KIDNEY_SEED, rings: int = 72, sectors: int = 288) -> TriangleMesh:
    """The top of a kidney as a polar-grid height field (metres, highest point not yet at 0).

    The height over normalised radius ``rho`` is ellipsoidal, ``H sqrt(1 - rho^2)``, plus seeded
    Gaussian lumps (±0.8 mm) that fade out towards the rim, so the surface is not a pure
    quadric for the reconstruction to fit.
    """
    rng = np.random.default_rng(seed)
    theta = np.linspace(0.0, 2 * math.pi, sectors, endpoint=False)
    rb = _kidney_boundary_radius(theta, rng)
    # Rings bunch up towards the rim, where the ellipsoidal profile steepens.
    rho = np.sin(np.linspace(0.0, math.pi / 2, rings + 1)[1:])
    x = (rho[:, None] * rb[None, :]) * np.cos(theta)[None, :]
    y = (rho[:, None] * rb[None, :]) * np.sin(theta)[None, :]
    # Bending the whole plane (x, y) -> (x, y + k x^2) lifts the poles: the medial side turns
    # concave and the lateral side convex, the kidney's bean shape. It is a bijection of the
    # plane, so the polar grid stays a valid height-field triangulation.
    y = y + KIDNEY_BEND * x**2
    # Stop just short of rho = 1: there the ellipsoid's wall is vertical and the top view has
    # no height to answer with.
    rr = rho * 0.995
    z = KIDNEY_HEIGHT * np.sqrt(1.0 - rr**2)[:, None] * np.ones_like(theta)[None, :]
    centres = rng.uniform([-0.04, -0.02], [0.04, 0.02], size=(6, 2))
    amps = rng.uniform(-0.8e-3, 0.8e-3, size=6)
    sig = rng.uniform(0.008, 0.015, size=6)
    fade = (1.0 - rho**2)[:, None]
    for c, a_, s in zip(centres, amps, sig, strict=True):
        z = z + a_ * fade * np.exp(-((x - c[0]) ** 2 + (y - c[1]) ** 2) / (2 * s * s))
    z0 = KIDNEY_HEIGHT + float(
        sum(
            a_ * math.exp(-(c[0] ** 2 + c[1] ** 2) / (2 * s * s))
            for c, a_, s in zip(centres, amps, sig, strict=True)
        )
    )
    verts = np.vstack([[0.0, 0.0, z0], np.column_stack([x.ravel(), y.ravel(), z.ravel()])])
    faces = []
    idx = 1 + np.arange(rings * sectors).reshape(rings, sectors)
    nxt = np.roll(np.arange(sectors), -1)
    faces.append(np.column_stack([np.zeros(sectors, dtype=np.int64), idx[0], idx[0, nxt]]))
    a = idx[:-1]
    b = idx[1:]
    a2 = idx[:-1][:, nxt]
    b2 = idx[1:][:, nxt]
    faces.append(np.stack([a, b, b2], -1).reshape(-1, 3))
    faces.append(np.stack([a, b2, a2], -1).reshape(-1, 3))
    return TriangleMesh(verts, np.concatenate(faces))


def builtin_spec(name: str) -> dict[str, Any]:
    """The spec dict of a built-in phantom (the kidney's holds its generated mesh)."""
    if name == "planar":
        return {
            "name": "planar",
            "surface": {"kind": "plane", "size": [0.04, 0.04], "thickness": 0.015},
            "material": dict(_TISSUE),
            "tumours": [
                {
                    # A flat elliptical inclusion 3 mm thick (the former ellipsoid's outline).
                    "shape": "extruded_polygon",
                    "polygon": ellipse_polygon((0.002, -0.001), (0.0085, 0.0064), 0.3).tolist(),
                    "depth": 0.0025,
                    "height": 0.003,
                    "youngs_modulus": _TUMOUR_E,
                }
            ],
            "sensor": dict(_SENSOR),
        }
    if name == "curved":
        cylinder = Cylinder((0.05, 0.06), 0.06, "y")
        plate = conformal_plate_mesh(
            cylinder.height,
            ellipse_polygon((0.014, -0.002), (0.0065, 0.0055), 0.4, n=256),
            depth=0.002,
            thickness=0.003,
        )
        return {
            "name": "curved",
            "surface": {
                "kind": "cylinder",
                "size": [0.05, 0.06],
                "radius": 0.06,
                "axis": "y",
                "thickness": 0.015,
            },
            "material": dict(_TISSUE),
            "tumours": [
                {
                    # An elliptical plate 3 mm thick bent with the surface, 2 mm under it (a
                    # flat horizontal one on this slope would have 0.1 to 3.2 mm of cover).
                    "shape": "mesh",
                    "mesh": plate,
                    "youngs_modulus": _TUMOUR_E,
                },
                {
                    "shape": "disc",
                    "center": [-0.002, -0.015],
                    "radius": 0.006,
                    "depth": 0.002,
                    "height": 0.004,
                    "youngs_modulus": _TUMOUR_E,
                },
                {
                    "shape": "extruded_polygon",
                    "polygon": (
                        np.array(
                            [
                                [-10.6, 16.6],
                                [-3.1, 20.4],
                                [4.9, 17.7],
                                [6.0, 10.7],
                                [0.1, 5.4],
                                [-8.5, 8.1],
                            ]
                        )
                        * 1e-3
                    ).tolist(),
                    "depth": 0.002,
                    "height": 0.004,
                    "youngs_modulus": _TUMOUR_E,
                },
            ],
            "sensor": dict(_SENSOR),
        }
    if name == "kidney":
        rng = np.random.default_rng(KIDNEY_SEED + 1)
        # Roughness 0.4 gives the blob lobes and a shallow concavity, the irregular outline
        # that edge tracing must follow rather than an ellipse it could fit.
        poly = smooth_random_polygon(
            rng, KIDNEY_TUMOUR_AREA, center=(-0.010, -0.004), roughness=0.4
        )
        return {
            "name": "kidney",
            "surface": {"kind": "mesh", "mesh": kidney_mesh(), "thickness": 0.03},
            "material": dict(_TISSUE),
            "tumours": [
                {
                    "shape": "extruded_polygon",
                    "polygon": poly.tolist(),
                    "depth": 0.003,
                    "height": 0.005,
                    "youngs_modulus": _TUMOUR_E,
                }
            ],
            "sensor": dict(_SENSOR),
        }
    raise ValueError(f"name: unknown built-in phantom {name!r} (built-ins: {list_builtin()})")
