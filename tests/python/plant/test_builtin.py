"""Built-in phantoms: the seed paper's scale, file-free, deterministic."""

from __future__ import annotations

import time

import numpy as np
import pytest
from shapely import contains_xy
from shapely.geometry import Polygon

from rmis.plant import builtin
from rmis.plant.phantom import load_phantom, phantom_from_dict


def test_list_and_load_every_builtin():
    assert builtin.list_builtin() == ["planar", "curved", "kidney"]
    for name in builtin.list_builtin():
        p = load_phantom(name)
        assert p.name == name
        assert p.material.youngs_modulus == 30e3
        assert all(t.youngs_modulus == 60e3 for t in p.tumours)
        assert all(d > 0 for d in p.tumour_depths())  # buried, not touching the surface
        assert load_phantom(name) is p  # built once per process


def test_planar_scale():
    p = load_phantom("planar")
    assert p.surface.kind == "plane" and p.surface.size == (0.04, 0.04)
    assert p.thickness == 0.015
    (area,) = p.tumour_areas()
    assert area == pytest.approx(170e-6, rel=0.02)
    assert 0.002 <= p.tumour_depths()[0] <= 0.003


def test_curved_has_three_different_shapes_of_400_mm2():
    p = load_phantom("curved")
    assert p.surface.kind == "cylinder"
    assert sorted(t.shape for t in p.tumours) == ["disc", "extruded_polygon", "mesh"]
    assert sum(p.tumour_areas()) == pytest.approx(400e-6, rel=0.02)
    outlines = p.outlines()
    for i in range(3):
        for j in range(i + 1, 3):
            # Separate tumours, with room between them for edge scans.
            assert outlines[i].distance(outlines[j]) > 0.002


def test_builtin_tumours_have_walls():
    # Like the seed paper's cast inclusions: flat shapes a few mm thick, no tapered ellipsoid.
    for name in builtin.list_builtin():
        for t in load_phantom(name).tumours:
            assert t.shape != "ellipsoid"
            xy = np.array(t.outline().representative_point().coords)
            top, bottom = t.column(xy)
            assert 0.002 <= top[0] - bottom[0] <= 0.006


def test_curved_plate_follows_the_surface_2_mm_under_it():
    p = load_phantom("curved")
    plate = p.tumours[0]
    assert plate.area == pytest.approx(112.3e-6, rel=1e-3)
    # Sample the plate's interior (the rim is a polygon of 256 vertices).
    inner = plate.outline().buffer(-0.3e-3)
    x0, y0, x1, y1 = inner.bounds
    g = np.stack(np.meshgrid(np.linspace(x0, x1, 25), np.linspace(y0, y1, 25)), -1).reshape(-1, 2)
    g = g[contains_xy(inner, g[:, 0], g[:, 1])]
    top, bottom = plate.column(g)
    cover = p.surface.height(g) - top
    np.testing.assert_allclose(cover, 0.002, atol=5e-6)
    np.testing.assert_allclose(top - bottom, 0.003, atol=1e-9)


def test_ellipse_polygon_and_conformal_plate():
    v = builtin.ellipse_polygon((0.001, 0.002), (0.004, 0.002), 0.5, n=64)
    poly = Polygon(v)
    assert poly.exterior.is_ccw and poly.area == pytest.approx(np.pi * 0.004 * 0.002, rel=1e-12)
    mesh = builtin.conformal_plate_mesh(lambda xy: np.zeros(len(xy)), v, 0.001, 0.002, rings=3)
    assert mesh.boundary_edge_count() == 0
    lo, hi = mesh.bounds()
    assert lo[2] == pytest.approx(-0.003) and hi[2] == pytest.approx(-0.001)


def test_kidney_scale_and_irregular_tumour():
    p = load_phantom("kidney")
    xmin, xmax, ymin, ymax = p.surface.bounds
    assert 0.100 <= xmax - xmin <= 0.120
    assert ymax - ymin < 0.7 * (xmax - xmin)
    fp = p.surface.footprint
    # Bean-shaped: the concave medial side and the hilum make the outline non-convex (an
    # ellipse's hull ratio is 1).
    assert fp.convex_hull.area > 1.015 * fp.area
    (t,) = p.tumours
    assert t.area == pytest.approx(100e-6, rel=0.02)
    outline = t.outline()
    assert outline.convex_hull.area > 1.005 * outline.area  # irregular, not an ellipse
    assert p.surface.max_height == pytest.approx(0.0, abs=1e-12)


def test_kidney_is_deterministic_and_seeded():
    a = builtin.kidney_mesh()
    b = builtin.kidney_mesh()
    np.testing.assert_array_equal(a.vertices, b.vertices)
    c = builtin.kidney_mesh(seed=1)
    assert not np.allclose(a.vertices, c.vertices)
    s1, s2 = builtin.builtin_spec("kidney"), builtin.builtin_spec("kidney")
    assert s1["tumours"][0]["polygon"] == s2["tumours"][0]["polygon"]


def test_builtins_need_no_shared_data(monkeypatch, tmp_path):
    monkeypatch.setenv("RMIS_SHARED_DATA", str(tmp_path / "nowhere"))
    for name in builtin.list_builtin():
        # Rebuild from the spec (the cached phantom would hide a hidden file dependency).
        p = phantom_from_dict(builtin.builtin_spec(name))
        assert len(p.tumours) >= 1


def test_smooth_random_polygon():
    rng = np.random.default_rng(3)
    v = builtin.smooth_random_polygon(rng, 80e-6, center=(0.01, -0.02))
    poly = Polygon(v)
    assert poly.is_valid and poly.exterior.is_ccw
    assert poly.area == pytest.approx(80e-6, rel=1e-12)
    np.testing.assert_allclose([poly.centroid.x, poly.centroid.y], [0.01, -0.02], atol=1e-3)
    with pytest.raises(ValueError, match="area"):
        builtin.smooth_random_polygon(rng, 0.0)
    with pytest.raises(ValueError, match="name"):
        builtin.builtin_spec("liver")


def test_kidney_queries_are_fast_enough_for_500_hz():
    s = load_phantom("kidney").surface
    pts = np.random.default_rng(0).uniform([-0.04, -0.015], [0.04, 0.015], size=(3000, 2)).tolist()
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for x, y in pts:
            s.height_normal_at(x, y)
        best = min(best, (time.perf_counter() - t0) / len(pts))
    assert best < 20e-6
