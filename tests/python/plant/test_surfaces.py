"""Surface queries against analytic answers: plane, cylinder, sphere cap, and a mesh of a cap."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from scipy.spatial import cKDTree

from rmis.geometry import TriangleMesh
from rmis.plant.surfaces import Cylinder, MeshSurface, Plane, SphereCap

R = 0.06


def surfaces():
    return [
        Plane((0.04, 0.03)),
        Cylinder((0.05, 0.04), R, "y"),
        Cylinder((0.04, 0.05), R, "x"),
        SphereCap((0.05, 0.04), R),
    ]


def grid(surface, n=25, shrink=0.999):
    xmin, xmax, ymin, ymax = surface.bounds
    gx, gy = np.meshgrid(np.linspace(xmin, xmax, n) * shrink, np.linspace(ymin, ymax, n) * shrink)
    return np.column_stack([gx.ravel(), gy.ravel()])


def dense_samples(surface, n=401):
    """Surface points on an n × n grid over the footprint."""
    xy = grid(surface, n, 1.0)
    return np.column_stack([xy, surface.height(xy)])


def test_analytic_heights_and_normals():
    rng = np.random.default_rng(0)
    xy = rng.uniform([-0.02, -0.015], [0.02, 0.015], size=(200, 2))
    x, y = xy.T
    h, n = Plane((0.04, 0.03)).height_normal(xy)
    assert np.all(h == 0) and np.all(n == [0, 0, 1])
    h, n = Cylinder((0.05, 0.04), R, "y").height_normal(xy)
    np.testing.assert_allclose(h, np.sqrt(R**2 - x**2) - R, atol=1e-15)
    np.testing.assert_allclose(n, np.column_stack([x / R, 0 * x, np.sqrt(R**2 - x**2) / R]))
    h, _ = Cylinder((0.05, 0.04), R, "x").height_normal(xy)
    np.testing.assert_allclose(h, np.sqrt(R**2 - y**2) - R, atol=1e-15)
    h, n = SphereCap((0.05, 0.04), R).height_normal(xy)
    np.testing.assert_allclose(h, np.sqrt(R**2 - x**2 - y**2) - R, atol=1e-15)
    # The sphere's normal points from its centre (0, 0, -R) through the surface point.
    p = np.column_stack([xy, h]) - [0, 0, -R]
    np.testing.assert_allclose(n, p / R, atol=1e-12)


@pytest.mark.parametrize("surface", surfaces(), ids=lambda s: f"{s.kind}")
def test_normals_are_unit_and_match_the_height_gradient(surface):
    xy = grid(surface, 15, 0.9)
    h, n = surface.height_normal(xy)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
    e = 1e-6
    ex, ey = np.array([e, 0.0]), np.array([0.0, e])
    gx = (surface.height(xy + ex) - surface.height(xy - ex)) / (2 * e)
    gy = (surface.height(xy + ey) - surface.height(xy - ey)) / (2 * e)
    expect = np.column_stack([-gx, -gy, np.ones_like(gx)])
    expect /= np.linalg.norm(expect, axis=1, keepdims=True)
    np.testing.assert_allclose(n, expect, atol=1e-6)
    assert np.nanmax(h) <= 0 and surface.height(np.zeros((1, 2)))[0] == 0  # apex at z = 0


@pytest.mark.parametrize("surface", surfaces(), ids=lambda s: f"{s.kind}")
def test_scalar_path_matches_vectorised_and_nan_outside(surface):
    xy = grid(surface, 9, 0.95)
    h, n = surface.height_normal(xy)
    for k in range(len(xy)):
        got = surface.height_normal_at(float(xy[k, 0]), float(xy[k, 1]))
        assert all(isinstance(v, float) for v in got)
        np.testing.assert_allclose(got, [h[k], *n[k]], atol=1e-15)
    xmax = surface.bounds[1]
    out = np.array([[xmax * 1.01, 0.0], [0.0, 1.0]])
    assert np.all(np.isnan(surface.height(out)))
    assert np.all(np.isnan(surface.normal(out)))
    assert all(math.isnan(v) for v in surface.height_normal_at(xmax * 1.01, 0.0))
    assert not surface.contains_xy(out).any() and surface.contains_xy(np.zeros((1, 2)))[0]


@pytest.mark.parametrize("surface", surfaces(), ids=lambda s: f"{s.kind}")
def test_closest_point_against_dense_sampling(surface):
    rng = np.random.default_rng(1)
    xmin, xmax, ymin, ymax = surface.bounds
    # Points above, below and beside the patch, including well off the footprint.
    p = rng.uniform([1.6 * xmin, 1.6 * ymin, -0.02], [1.6 * xmax, 1.6 * ymax, 0.02], size=(150, 3))
    q, n = surface.closest_point(p)
    d = np.linalg.norm(p - q, axis=1)
    # The answer lies on the surface ...
    hq = surface.height(q[:, :2] * (1 - 1e-12))
    np.testing.assert_allclose(q[:, 2], hq, atol=1e-12)
    np.testing.assert_allclose(n, surface.normal(q[:, :2] * (1 - 1e-12)), atol=1e-9)
    # ... and no sample of the surface is closer.
    ds, _ = cKDTree(dense_samples(surface)).query(p)
    assert np.all(d <= ds + 1e-12)
    assert np.all(ds - d < 2e-4)  # a 0.125 mm sample grid comes this close


def test_closest_point_analytic_cases():
    cyl = Cylinder((0.05, 0.04), R, "y")
    # Inside the footprint band the closest point is the radial projection from the axis.
    p = np.array([[0.01, 0.005, 0.004], [-0.015, -0.01, -0.006]])
    q, n = cyl.closest_point(p)
    axis = np.array([[p[0, 0] * 0, 0, -R]])
    radial = p - [0, 0, -R]
    radial[:, 1] = 0
    np.testing.assert_allclose(
        q[:, [0, 2]], (axis + R * radial / np.linalg.norm(radial, axis=1, keepdims=True))[:, [0, 2]]
    )
    np.testing.assert_allclose(q[:, 1], p[:, 1])
    np.testing.assert_allclose(n, radial / np.linalg.norm(radial, axis=1, keepdims=True))
    sd = cyl.signed_distance(p)
    np.testing.assert_allclose(sd, np.linalg.norm(radial, axis=1) - R)
    cap = SphereCap((0.05, 0.04), R)
    p = np.array([[0.004, -0.003, 0.002], [0.0, 0.0, -0.01], [0.0, 0.0, -R]])
    sd = cap.signed_distance(p)
    np.testing.assert_allclose(sd, np.linalg.norm(p - [0, 0, -R], axis=1) - R)
    # Off the footprint the closest point is on the rim, and distance is positive even below.
    q, _ = cap.closest_point(np.array([[0.04, 0.0, -0.02]]))
    assert q[0, 0] == pytest.approx(0.025)
    assert cap.signed_distance(np.array([[0.04, 0.0, -0.02]]))[0] > 0
    pl = Plane((0.04, 0.03))
    np.testing.assert_allclose(
        pl.signed_distance(np.array([[0.01, 0, 0.003], [0, 0, -0.002]])), [0.003, -0.002]
    )


def test_validation_names_the_field():
    with pytest.raises(ValueError, match=r"size\[1\]: must be > 0"):
        Plane((0.04, -0.01))
    with pytest.raises(ValueError, match="radius"):
        Cylinder((0.2, 0.04), 0.05, "y")  # half-width 0.1 exceeds the radius
    with pytest.raises(ValueError, match="axis"):
        Cylinder((0.04, 0.04), 0.05, "z")
    with pytest.raises(ValueError, match="radius"):
        SphereCap((0.08, 0.08), 0.05)  # corners off the sphere
    with pytest.raises(ValueError, match="points"):
        Plane((0.04, 0.04)).closest_point(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="radius: must be a number, got True"):
        Cylinder((0.04, 0.04), True, "y")


@pytest.mark.parametrize("surface", surfaces()[1:], ids=lambda s: f"{s.kind}")
def test_to_mesh_vertices_lie_on_surface(surface):
    m = surface.to_mesh(1e-3)
    np.testing.assert_allclose(m.vertices[:, 2], surface.height(m.vertices[:, :2]), atol=1e-15)
    xmin, _, _, ymax = surface.bounds
    assert m.vertices[:, 0].min() == xmin and m.vertices[:, 1].max() == ymax
    assert np.all(m.face_normals()[:, 2] > 0)  # facing up
    # Area of the triangulated patch converges to the patch's true area from below.
    assert m.area() <= _true_area(surface) and m.area() > 0.999 * _true_area(surface)


def _true_area(s):
    xy = grid(s, 801, 1.0)
    n = s.normal(xy)
    w = (s.size[0] * s.size[1]) / len(xy)
    return float(np.sum(w / n[:, 2]))


# ----------------------------------------------------------------------------- mesh surface


def cap_mesh(radius=R, size=(0.05, 0.04), pitch=0.5e-3, offset=(0.0, 0.0, 0.0)):
    cap = SphereCap(size, radius)
    m = cap.to_mesh(pitch)
    return cap, m.translated(offset)


@pytest.fixture(scope="module")
def mesh_cap():
    cap, m = cap_mesh()
    return cap, MeshSurface(m)


def test_mesh_surface_matches_the_analytic_cap(mesh_cap):
    cap, ms = mesh_cap
    xy = grid(cap, 41, 0.97)
    h, n = ms.height_normal(xy)
    ha, na = cap.height_normal(xy)
    # Facets of a 0.5 mm grid on a 60 mm sphere deviate ~0.5 µm; the raster adds less.
    assert np.max(np.abs(h - ha)) < 2e-6
    ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n, na), -1, 1)))
    assert ang.max() < 0.5
    for k in range(0, len(xy), 97):
        np.testing.assert_allclose(ms.height_normal_at(*xy[k]), [h[k], *n[k]], atol=1e-12)
    assert ms.footprint.area == pytest.approx(0.05 * 0.04, rel=1e-6)
    np.testing.assert_allclose(ms.bounds, cap.bounds, atol=1e-12)
    assert np.isnan(ms.height(np.array([[0.03, 0.0]])))[0]


def test_mesh_surface_closest_point_is_exact_on_its_triangles(mesh_cap):
    cap, ms = mesh_cap
    rng = np.random.default_rng(4)
    p = rng.uniform([-0.02, -0.015, -0.006], [0.02, 0.015, 0.004], size=(60, 3))
    q, _ = ms.closest_point(p)
    qa, _ = cap.closest_point(p)
    d = np.linalg.norm(p - q, axis=1)
    # Distances agree to the facets' sag (~0.5 µm); the foot point may slide further along the
    # surface, by the facet tilt (< 0.25°) times the distance.
    np.testing.assert_allclose(d, np.linalg.norm(p - qa, axis=1), atol=2e-6)
    assert np.max(np.linalg.norm(q - qa, axis=1)) < 5e-5
    v = ms.top_mesh.vertices
    dv = np.array([np.min(np.linalg.norm(v - pk, axis=1)) for pk in p])
    assert np.all(d <= dv + 1e-15)  # never worse than the nearest vertex
    np.testing.assert_allclose(ms.signed_distance(p), cap.signed_distance(p), atol=2e-6)


def test_mesh_recentring_and_transform():
    cap, m = cap_mesh(offset=(3.0, -2.0, 5.0))
    # File units in mm, and a mesh lying on its side: rotate +x up to +z.
    mm = m.scaled(1000.0)
    rot = np.array([[0, 0, -1, 0], [0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1.0]])  # z -> x
    side = mm.transformed(np.linalg.inv(rot))
    ms, offset = MeshSurface.from_mesh(side, scale=1e-3, transform=rot)
    assert ms.max_height == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_allclose(ms.bounds, cap.bounds, atol=1e-12)
    xy = grid(cap, 11, 0.9)
    np.testing.assert_allclose(ms.height(xy), cap.height(xy), atol=2e-6)
    np.testing.assert_allclose(offset, [-3.0, 2.0, -5.0], atol=1e-9)


def test_closed_mesh_top_only(box_mesh):
    sx, sy, sz = 0.04, 0.02, 0.01
    ms = MeshSurface(box_mesh((sx, sy, sz), (0.0, 0.0, -sz / 2)))  # top face at z = 0
    assert ms.top_mesh.n_faces == 2 and np.all(ms.top_mesh.vertices[:, 2] == 0)
    assert ms.signed_distance(np.array([[0.0, 0.0, -0.009]]))[0] == pytest.approx(-0.009)


def test_mesh_scalar_query_is_fast(mesh_cap):
    _, ms = mesh_cap
    rng = np.random.default_rng(2)
    pts = rng.uniform(-0.015, 0.015, size=(5000, 2)).tolist()
    f = ms.height_normal_at
    best = math.inf
    for _ in range(3):  # best of three: other processes on a shared box only ever add time
        t0 = time.perf_counter()
        for x, y in pts:
            f(x, y)
        best = min(best, (time.perf_counter() - t0) / len(pts))
    per_call = best
    # The contact loop needs ≲ 20 µs per query at 500 Hz; allow headroom on a loaded CI box.
    assert per_call < 20e-6


def test_mesh_surface_rejects_meshes_with_nothing_on_top():
    v = np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0.0]])  # wound clockwise from above: faces down
    with pytest.raises(ValueError, match="visible from above"):
        MeshSurface(TriangleMesh(v, [[0, 1, 2]]))
    with pytest.raises(ValueError, match="resolution"):
        MeshSurface(TriangleMesh(v, [[0, 2, 1]]), resolution=0.0)
