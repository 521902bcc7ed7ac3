"""Tumour shapes: outlines, containment and vertical columns against their closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import Point

from rmis.geometry import TriangleMesh
from rmis.plant.materials import Material
from rmis.plant.tumours import Disc, Ellipsoid, ExtrudedPolygon, MeshTumour


def test_ellipsoid_outline_contains_column():
    e = Ellipsoid((0.002, -0.001, -0.006), (0.008, 0.005, 0.003), 60e3, angle=0.5)
    poly = e.outline()
    assert len(poly.exterior.coords) - 1 >= 256
    assert poly.exterior.is_ccw
    assert poly.area == pytest.approx(math.pi * 0.008 * 0.005, rel=1e-4)
    assert e.area == poly.area
    # The long axis points along angle 0.5: a point 7 mm out along it is inside, across is not.
    d = np.array([math.cos(0.5), math.sin(0.5)])
    c = np.array(e.center[:2])
    assert poly.contains(Point(*(c + 0.007 * d)))
    assert not poly.contains(Point(*(c + 0.007 * np.array([-d[1], d[0]]))))
    top, bot = e.column(np.array([c, c + 0.007 * d, c + 0.01 * d]))
    np.testing.assert_allclose(top[:2], [-0.003, -0.006 + 0.003 * math.sqrt(1 - (7 / 8) ** 2)])
    np.testing.assert_allclose(bot[:2], [-0.009, -0.006 - 0.003 * math.sqrt(1 - (7 / 8) ** 2)])
    assert np.isnan(top[2]) and np.isnan(bot[2])
    rng = np.random.default_rng(0)
    p = rng.uniform([-0.008, -0.008, -0.01], [0.012, 0.008, -0.002], size=(20000, 3))
    local = p - e.center
    ca, sa = math.cos(0.5), math.sin(0.5)
    u = (ca * local[:, 0] + sa * local[:, 1]) / 0.008
    v = (-sa * local[:, 0] + ca * local[:, 1]) / 0.005
    w = local[:, 2] / 0.003
    np.testing.assert_array_equal(e.contains(p), u**2 + v**2 + w**2 <= 1)
    # The rotated bounding box is tight: the outline touches it on all four sides.
    lo, hi = e.bounds3d()
    xmin, ymin, xmax, ymax = poly.bounds
    np.testing.assert_allclose([xmin, ymin, xmax, ymax], [lo[0], lo[1], hi[0], hi[1]], atol=1e-7)


def test_disc_and_polygon_are_vertical_prisms():
    d = Disc((0.01, 0.0), 0.004, -0.002, 0.003, 50e3)
    assert d.outline().area == pytest.approx(math.pi * 0.004**2, rel=1e-4)
    p = np.array(
        [[0.01, 0.0, -0.0025], [0.013, 0.0, -0.0049], [0.015, 0, -0.003], [0.01, 0, -0.0051]]
    )
    assert d.contains(p).tolist() == [True, True, False, False]
    top, bot = d.column(p[:, :2])
    np.testing.assert_allclose(top[:2], -0.002)
    np.testing.assert_allclose(bot[:2], -0.005)
    # A clockwise L-shape comes back counter-clockwise, with its notch outside.
    lshape = [[0, 0], [0, 0.01], [0.004, 0.01], [0.004, 0.004], [0.01, 0.004], [0.01, 0]]
    t = ExtrudedPolygon(lshape, -0.001, 0.002, 20e3)
    assert t.outline().exterior.is_ccw
    assert t.area == pytest.approx(0.01 * 0.004 + 0.006 * 0.004)
    q = np.array([[0.002, 0.008, -0.002], [0.008, 0.008, -0.002], [0.008, 0.002, -0.0015]])
    assert t.contains(q).tolist() == [True, False, True]
    assert t.contains(np.array([[0.002, 0.002, -0.0031]])).tolist() == [False]


def test_invalid_shapes_name_the_field():
    with pytest.raises(ValueError, match=r"radii\[1\]: must be > 0"):
        Ellipsoid((0, 0, 0), (0.01, -0.002, 0.003), 60e3)
    with pytest.raises(ValueError, match="youngs_modulus: must be > 0"):
        Disc((0, 0), 0.004, 0, 0.003, 0.0)
    with pytest.raises(ValueError, match="polygon: not a simple polygon"):
        ExtrudedPolygon([[0, 0], [1, 1], [1, 0], [0, 1]], 0, 1, 1e3)  # a bow tie
    with pytest.raises(ValueError, match="polygon"):
        ExtrudedPolygon([[0, 0], [1, 1]], 0, 1, 1e3)
    with pytest.raises(ValueError, match="height"):
        Disc((0, 0), 0.004, 0, -0.001, 1e3)


def test_a_bool_is_not_a_length_or_a_modulus():
    # float(True) is 1.0: the old shared check took True for a 1 m radius.
    with pytest.raises(ValueError, match="radius: must be a number, got True"):
        Disc((0, 0), True, 0, 0.003, 60e3)
    with pytest.raises(ValueError, match="height: must be a number, got True"):
        ExtrudedPolygon([[0, 0], [0.01, 0], [0, 0.01]], 0, True, 60e3)
    with pytest.raises(ValueError, match="youngs_modulus: must be a number, got True"):
        Ellipsoid((0, 0, 0), (0.01, 0.01, 0.003), True)


def test_material_is_carried():
    m = Material(youngs_modulus=10e3)
    t = Disc((0, 0), 0.004, 0, 0.003, 10e3, m)
    assert t.material is m and t.youngs_modulus == 10e3  # soft tumours are allowed
    with pytest.raises(ValueError, match="material"):
        Disc((0, 0), 0.004, 0, 0.003, 10e3, "soft")


def test_mesh_tumour_matches_its_sphere(sphere_mesh):
    c = np.array([0.001, -0.002, -0.008])
    r = 0.004
    t = MeshTumour(sphere_mesh(r, c, n_lat=32, n_lon=64), 60e3)
    assert t.outline().area == pytest.approx(math.pi * r * r, rel=5e-3)
    assert t.outline().exterior.is_ccw
    rng = np.random.default_rng(1)
    p = c + rng.uniform(-1.2 * r, 1.2 * r, size=(20000, 3))
    dist = np.linalg.norm(p - c, axis=1)
    inside = t.contains(p)
    # Facets cut inside the sphere by at most r (1 - cos(pi/32)) ≈ 0.5 % of r.
    sure = (dist < 0.99 * r) | (dist > 1.001 * r)
    np.testing.assert_array_equal(inside[sure], dist[sure] < r)
    top, bot = t.column(c[None, :2])
    assert top[0] == pytest.approx(c[2] + r, rel=1e-9) and bot[0] == pytest.approx(c[2] - r)


def test_mesh_tumour_must_be_closed_but_may_repeat_faces(sphere_mesh):
    c = np.array([0.0, 0.0, -0.01])
    full = sphere_mesh(0.004, c, n_lat=8, n_lon=16)
    with pytest.raises(ValueError, match="not closed"):
        MeshTumour(full.submesh(np.arange(full.n_faces) >= 3), 60e3)
    # Doubled faces (edges used 4 times) still bound a solid; their crossings count once.
    doubled = TriangleMesh(full.vertices, np.concatenate([full.faces, full.faces[::-1]]))
    t = MeshTumour(doubled, 60e3)
    p = np.array([[0.0, 0.0, -0.01], [0.0005, 0.0005, -0.007], [0.0, 0.0, -0.005]])
    assert t.contains(p).tolist() == [True, True, False]
