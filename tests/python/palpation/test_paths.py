"""FM-1 raster and TL-1 edge-scan paths (rmis.palpation.raster, rmis.palpation.edge_scan)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import shapely
from shapely.geometry import Point, box

from rmis.palpation import (
    CloudSurface,
    SweepPath,
    edge_scan_paths,
    project_to_offset,
    raster_paths,
    regression_line,
)
from rmis.plant.surfaces import Cylinder, Plane, SphereCap

SIZE = (0.04, 0.04)
SURFACES = {
    "plane": Plane(SIZE),
    "cylinder": Cylinder(SIZE, radius=0.06, axis="y"),
    "sphere_cap": SphereCap(SIZE, radius=0.06),
}


class TiltedPlane:
    """z = a x + b y + c over a square: the minimal surface protocol, no plant import."""

    def __init__(self, a=0.15, b=-0.25, c=0.002, half=0.02):
        self.a, self.b, self.c, self.half = a, b, c, half
        self.footprint = box(-half, -half, half, half)

    def height_normal(self, xy):
        xy = np.asarray(xy, float).reshape(-1, 2)
        ok = np.all(np.abs(xy) <= self.half, axis=1)
        h = np.where(ok, self.a * xy[:, 0] + self.b * xy[:, 1] + self.c, np.nan)
        n = np.tile(
            np.array([-self.a, -self.b, 1.0]) / math.hypot(self.a, self.b, 1.0), (len(xy), 1)
        )
        n[~ok] = np.nan
        return h, n


def assert_on_offset_surface(surface, path: SweepPath, depth: float, tol=1e-12, tol_n=None):
    """Each target lies ``depth`` below the surface along the surface's normal there."""
    q = path.points + depth * path.normals
    h, n = surface.height_normal(q[:, :2])
    np.testing.assert_allclose(q[:, 2], h, atol=tol, rtol=0)
    np.testing.assert_allclose(path.normals, n, atol=tol if tol_n is None else tol_n, rtol=0)
    np.testing.assert_allclose(np.linalg.norm(path.normals, axis=1), 1.0, atol=1e-12)


# ============================================================================ regression line


@pytest.mark.parametrize("method", ["ols", "pca"])
@pytest.mark.parametrize("angle", [0.0, 0.5])
def test_regression_line_on_a_tilted_plane_lies_in_the_plane(method, angle):
    rng = np.random.default_rng(3)
    u_dir = np.array([math.cos(angle), math.sin(angle)])
    v_dir = np.array([-u_dir[1], u_dir[0]])
    u = rng.uniform(-0.015, 0.015, 400)
    v = 0.004 + rng.uniform(-0.001, 0.001, 400)  # a 2 mm strip whose centre is v = 4 mm
    xy = u[:, None] * u_dir + v[:, None] * v_dir
    a, b, c = 0.2, -0.1, 0.003
    pts = np.column_stack([xy, a * xy[:, 0] + b * xy[:, 1] + c])
    p0, d = regression_line(pts, u_dir, method)
    assert np.linalg.norm(d) == pytest.approx(1.0)
    assert d[:2] @ u_dir > 0
    for t in (-0.02, 0.0, 0.02):
        x, y, z = p0 + t * d
        assert z == pytest.approx(a * x + b * y + c, abs=1e-15)
    # The line runs down the strip: its v stays at the points' mean v.
    assert (p0[:2] @ v_dir) == pytest.approx(v.mean(), abs=1e-12)
    if method == "ols":
        assert d[:2] @ v_dir / (d[:2] @ u_dir) == pytest.approx(np.polyfit(u, v, 1)[0], abs=1e-12)


def test_regression_line_rejects_degenerate_input():
    with pytest.raises(ValueError, match="points"):
        regression_line(np.zeros((1, 3)))
    with pytest.raises(ValueError, match="spread"):
        regression_line([[0, 0, 0], [0, 1e-3, 0]], along=(1, 0))  # no extent along x
    with pytest.raises(ValueError, match="along"):
        regression_line(np.eye(3), along=(0, 0))
    with pytest.raises(ValueError, match="method"):
        regression_line(np.eye(3), method="ransac")


# ============================================================================ raster


@pytest.mark.parametrize("name", list(SURFACES))
def test_raster_paths_lie_at_depth_along_the_normal(name):
    surface = SURFACES[name]
    plan = raster_paths(surface, depth=3e-3, spacing=2e-3, step=0.5e-3, margin=2e-3)
    assert len(plan) == 18  # 36 mm of region / 2 mm strips
    roi = surface.footprint.buffer(-2e-3 + 1e-9)
    for p in plan.paths:
        assert p.kind == "raster"
        assert_on_offset_surface(surface, p, 3e-3)
        q = p.surface_points
        assert shapely.intersects_xy(roi, q[:, 0], q[:, 1]).all()
        seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
        assert seg.max() < 0.5e-3 * 1.1  # evenly spaced on the line, ~step on the surface
    assert plan.sweep_length == pytest.approx(sum(p.length for p in plan.paths))


def test_raster_on_a_plane_is_a_regular_boustrophedon():
    plan = raster_paths(SURFACES["plane"], spacing=2e-3, step=0.5e-3, margin=2e-3)
    ys = np.array([p.points[:, 1].mean() for p in plan.paths])
    np.testing.assert_allclose(np.diff(ys), 2e-3, atol=1e-12)  # one line per strip
    assert ys[0] == pytest.approx(-17e-3, abs=1e-12)  # strips tile [-18, 18] mm, centred
    for k, p in enumerate(plan.paths):
        np.testing.assert_allclose(p.points[:, 1], ys[k], atol=1e-12)  # straight
        np.testing.assert_allclose(p.points[:, 2], -3e-3, atol=1e-15)
        np.testing.assert_allclose(np.diff(p.points[:, 0]), (0.5e-3 if k % 2 == 0 else -0.5e-3))
        assert p.axis[0] == (1.0 if k % 2 == 0 else -1.0)
        assert p.index == k
    # Boustrophedon: each path starts where the previous one ended, one strip over.
    for prev, nxt in zip(plan.paths[:-1], plan.paths[1:], strict=True):
        assert np.linalg.norm(nxt.points[0, :2] - prev.points[-1, :2]) == pytest.approx(2e-3)


def test_raster_sweep_direction_follows_angle():
    plan = raster_paths(SURFACES["plane"], angle=math.pi / 2, margin=4e-3)
    for p in plan.paths:
        assert np.ptp(p.points[:, 0]) < 1e-12  # along y
        assert abs(p.axis[1]) == pytest.approx(1.0)


def test_moves_connect_paths_with_clearance():
    surface = SURFACES["sphere_cap"]
    plan = raster_paths(surface, depth=3e-3, clearance=4e-3)
    assert len(plan.moves) == len(plan.paths) + 1
    assert plan.moves[0].kind == "approach" and plan.moves[-1].kind == "retract"
    np.testing.assert_array_equal(plan.moves[0].points[-1], plan.paths[0].points[0])
    np.testing.assert_array_equal(plan.moves[-1].points[0], plan.paths[-1].points[-1])
    for i, move in enumerate(plan.moves[1:-1], start=1):
        assert move.kind == "transfer"
        np.testing.assert_array_equal(move.points[0], plan.paths[i - 1].points[-1])
        np.testing.assert_array_equal(move.points[-1], plan.paths[i].points[0])
        lifted = move.points[1:-1]
        h, _ = surface.height_normal(lifted[:, :2])
        ok = np.isfinite(h)
        assert np.all(lifted[ok, 2] - h[ok] >= 4e-3 - 1e-9)
    segs = plan.segments()
    assert segs[0] is plan.moves[0] and segs[1] is plan.paths[0] and segs[-1] is plan.moves[-1]
    assert plan.total_length == pytest.approx(plan.sweep_length + plan.travel_length)


def test_transfer_is_raised_over_a_bulge():
    # Two ends far apart across the top of a sphere: a straight line between the lifted ends
    # would cut the tissue; the move must stay clear of it everywhere.
    surface = SphereCap((0.04, 0.04), radius=0.03)
    plan = raster_paths(surface, spacing=18e-3, margin=1e-3, clearance=1e-3)
    assert len(plan) == 2
    move = plan.moves[1]
    a, b = move.points[1], move.points[-2]  # the lifted ends
    t = np.linspace(0, 1, 101)[1:-1, None]
    chord = a + t * (b - a)
    h_chord, _ = surface.height_normal(chord[:, :2])
    assert np.min(chord[:, 2] - h_chord) < 1e-3 - 1e-4  # the straight chord would come too close
    h, _ = surface.height_normal(move.points[1:-1, :2])
    assert np.min(move.points[1:-1, 2] - h) >= 1e-3 - 1e-9


def test_non_convex_region_splits_lines():
    roi = box(-0.015, -0.015, 0.015, 0.015).difference(box(-0.005, -0.005, 0.005, 0.005))
    plan = raster_paths(SURFACES["plane"], roi=roi, spacing=2e-3)
    for p in plan.paths:
        q = p.surface_points
        assert shapely.intersects_xy(roi.buffer(1e-9), q[:, 0], q[:, 1]).all()
    through_hole = [p for p in plan.paths if abs(p.points[0, 1]) < 0.005]
    assert through_hole and len(through_hole) == 2 * len(
        {round(p.points[0, 1], 6) for p in through_hole}
    )


def test_point_cloud_input_on_a_tilted_plane_is_exact():
    plane = TiltedPlane()
    g = np.linspace(-0.02, 0.02, 61)
    xy = np.column_stack([a.ravel() for a in np.meshgrid(g, g)])
    h, n = plane.height_normal(xy)
    cloud = np.column_stack([xy, h])
    plan = raster_paths(cloud, normals=n, depth=2e-3)
    assert len(plan) == 18
    for p in plan.paths:
        assert_on_offset_surface(plane, p, 2e-3, tol=1e-12)
    # One straight line per strip: the top views of consecutive paths about 2 mm apart.
    ys = [p.surface_points[:, 1].mean() for p in plan.paths]
    np.testing.assert_allclose(np.diff(ys), 2e-3, atol=0.35e-3)


def test_point_cloud_of_a_sphere_cap_is_close():
    cap = SURFACES["sphere_cap"]
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.02, 0.02, (6000, 2))
    h, n = cap.height_normal(xy)
    cloud = CloudSurface(np.column_stack([xy, h]), n, footprint=cap.footprint)
    plan = raster_paths(cloud, depth=3e-3)
    for p in plan.paths:
        # Interpolation between samples ~0.5 mm apart: heights to 20 µm, normals to 0.6°.
        assert_on_offset_surface(cap, p, 3e-3, tol=2e-5, tol_n=1e-2)


def test_project_to_offset_along_normal_and_vertical():
    cap = SURFACES["sphere_cap"]
    pts = np.array([[0.01, 0.005, 0.0], [0.0, 0.0, 0.001], [0.5, 0.0, 0.0]])
    o, _, ok = project_to_offset(cap, pts, depth=2e-3)
    assert ok.tolist() == [True, True, False]
    # Along the normal of a sphere: on the ray from its centre through the point.
    c = np.array([0.0, 0.0, -0.06])
    for i in (0, 1):
        r = (pts[i] - c) / np.linalg.norm(pts[i] - c)
        np.testing.assert_allclose(o[i], c + (0.06 - 2e-3) * r, atol=1e-12)
    o_v, _, _ = project_to_offset(cap, pts[:2], depth=2e-3, along_normal=False)
    h, nv = cap.height_normal(pts[:2, :2])
    np.testing.assert_allclose(o_v, np.column_stack([pts[:2, :2], h]) - 2e-3 * nv, atol=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(spacing=0.0), "spacing"),
        (dict(step=-1e-3), "step"),
        (dict(depth=-1e-3), "depth"),
        (dict(margin=0.03), "margin"),
        (dict(roi=box(1, 1, 2, 2)), "roi"),
        (dict(line_fit="ransac"), "line_fit"),
        (dict(angle=float("nan")), "angle"),
        (dict(normals=np.zeros((3, 3))), "normals"),
    ],
)
def test_raster_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        raster_paths(SURFACES["plane"], **kwargs)


def test_raster_bad_surfaces():
    with pytest.raises(ValueError, match="surface"):
        raster_paths(np.zeros((10, 3)))  # points without normals
    with pytest.raises(ValueError, match="normals"):
        raster_paths(np.zeros((10, 3)), normals=np.zeros((9, 3)))
    with pytest.raises(ValueError, match="normals"):
        CloudSurface(np.random.default_rng(0).normal(size=(10, 3)), -np.tile([0, 0, 1.0], (10, 1)))
    with pytest.raises(ValueError, match="points"):
        CloudSurface(np.full((10, 3), np.nan), np.tile([0, 0, 1.0], (10, 1)))


# ============================================================================ edge scans

CIRCLE_R = 7e-3


def circle(c=(0.0, 0.0), r=CIRCLE_R, n=512):
    return np.asarray(Point(*c).buffer(r, n // 4).exterior.coords)[:-1]


def test_edge_scans_on_a_circle_are_radial_8_mm_and_centred():
    plane = SURFACES["plane"]
    c = np.array([0.002, -0.001])
    plan = edge_scan_paths(plane, circle(c), 16, centroids=[c], direction="outward")
    assert len(plan) == 16
    angles = []
    for p in plan.paths:
        assert p.kind == "edge-scan" and p.tumour == 0
        assert_on_offset_surface(plane, p, 3e-3)
        q = p.surface_points[:, :2]
        # Radial: along the line from the centroid, from 3 mm to 11 mm out.
        rel = q - c
        radial = rel / np.linalg.norm(rel, axis=1, keepdims=True)
        np.testing.assert_allclose(radial, np.tile(p.axis, (len(q), 1)), atol=1e-9)
        r = np.linalg.norm(rel, axis=1)
        assert r[0] == pytest.approx(CIRCLE_R - 4e-3, abs=2e-6)
        assert r[-1] == pytest.approx(CIRCLE_R + 4e-3, abs=2e-6)
        assert p.length == pytest.approx(8e-3, abs=1e-9)
        # It crosses the outline at its middle, where its coordinate is `crossing`.
        assert p.crossing == pytest.approx(4e-3)
        assert np.linalg.norm(p.origin + p.crossing * p.axis - c) == pytest.approx(
            CIRCLE_R, abs=2e-6
        )
        assert np.all(np.diff(p.coordinate(q)) > 0)  # "outward": every path runs inner → outer
        angles.append(math.atan2(*(p.axis[::-1])))
    assert sorted(p.arc for p in plan.paths) == pytest.approx(np.arange(16) / 16)
    # Evenly spaced around the outline, the first on the +x ray.
    d = np.diff(np.unwrap(angles))
    np.testing.assert_allclose(np.abs(d), 2 * math.pi / 16, atol=1e-4)
    assert angles[0] == pytest.approx(0.0, abs=1e-4)


def test_shortest_order_alternates_and_travels_less():
    plane = SURFACES["plane"]
    alt = edge_scan_paths(plane, circle(), 16, clearance=0.0, depth=0.0)
    same = edge_scan_paths(plane, circle(), 16, clearance=0.0, depth=0.0, direction="outward")
    assert alt.travel_length < 0.6 * same.travel_length
    dirs = [np.sign(np.diff(p.coordinate(p.surface_points[:, :2]))[0]) for p in alt.paths]
    assert all(a == -b for a, b in itertools.pairwise(dirs))
    # Neighbouring paths around the loop: consecutive crossings one step apart in angle.
    ang = [math.atan2(p.axis[1], p.axis[0]) for p in alt.paths]
    steps = np.abs(np.angle(np.exp(1j * np.diff(ang))))
    np.testing.assert_allclose(steps, 2 * math.pi / 16, atol=1e-4)


def test_edge_scans_on_a_sphere_cap_follow_the_top_view_line():
    cap = SURFACES["sphere_cap"]
    plan = edge_scan_paths(cap, circle((0.005, 0.004)), 8, centroids=[(0.005, 0.004, -0.001)])
    for p in plan.paths:
        assert_on_offset_surface(cap, p, 3e-3)
        q = p.surface_points[:, :2]
        off = (q - p.origin) @ np.array([-p.axis[1], p.axis[0]])
        np.testing.assert_allclose(off, 0.0, atol=1e-12)  # on the designed top-view line
        cs = p.coordinate_of(p.points)  # probe positions → path coordinate
        np.testing.assert_allclose(np.sort(cs), np.linspace(0, 8e-3, len(cs)), atol=1e-12)


def test_several_tumours_are_scanned_one_after_another():
    plane = SURFACES["plane"]
    outl = [circle((-0.01, 0.0), 4e-3), circle((0.01, 0.005), 5e-3)]
    plan = edge_scan_paths(plane, outl, 8)
    tumours = [p.tumour for p in plan.paths]
    assert sorted(tumours) == [0] * 8 + [1] * 8
    assert tumours == sorted(tumours) or tumours == sorted(tumours, reverse=True)


def test_inner_offset_never_passes_the_centroid():
    plan = edge_scan_paths(SURFACES["plane"], circle(r=3e-3), 8, inner=4e-3, outer=2e-3)
    for p in plan.paths:
        assert p.crossing == pytest.approx(0.9 * 3e-3, abs=1e-6)
        r = np.linalg.norm(p.surface_points[:, :2], axis=1)
        assert r.min() == pytest.approx(0.3e-3, abs=1e-6)


def test_edge_scans_are_clipped_to_the_tissue():
    plane = Plane((0.02, 0.02))  # the circle's outer offsets reach past x = 10 mm
    plan = edge_scan_paths(plane, circle((0.004, 0.0)), 8)
    for p in plan.paths:
        assert plane.contains_xy(p.surface_points[:, :2]).all()
    assert min(p.length for p in plan.paths) < 7.5e-3


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        ((circle(), 2), {}, "n_paths"),
        ((circle(), 8), dict(inner=0.0, outer=0.0), "inner"),
        ((circle(), 8), dict(centroids=[(0, 0), (1, 1)]), "centroids"),
        ((circle(), 8), dict(direction="random"), "direction"),
        ((np.array([[0, 0], [1, 1], [1, 0], [0, 1]], float), 8), {}, "outlines\\[0\\]"),
        (([], 8), {}, "outlines"),
    ],
)
def test_edge_scan_bad_arguments(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        edge_scan_paths(SURFACES["plane"], *args, **kwargs)
