"""Parallel lines across a top-view region (rmis.geometry.lines): the shared raster layout."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString, MultiPolygon, Point, Polygon, box

from rmis.geometry.lines import parallel_lines, sample_count

SQUARE = box(-0.02, -0.02, 0.02, 0.02)


def test_a_centred_set_tiles_whole_bands_with_the_remainder_split():
    lines = parallel_lines(SQUARE, 3e-3)
    assert len(lines) == 13  # 40 mm holds 13 whole 3 mm bands, 1 mm left over
    assert lines.start == pytest.approx(-0.0195, abs=1e-15)
    np.testing.assert_allclose(np.diff(lines.offsets), 3e-3, atol=1e-15)
    np.testing.assert_allclose(lines.offsets, -lines.offsets[::-1], atol=1e-15)  # centred
    assert lines.extent == (-0.02, 0.02)
    # A width that is a whole number of spacings, up to rounding, keeps its last band.
    assert len(parallel_lines(box(0.0, 0.0, 0.04, 0.1 * 0.3), 0.1 * 0.1)) == 3


def test_a_set_from_an_edge_starts_there_and_keeps_a_line_on_the_far_edge():
    lines = parallel_lines(SQUARE, 4e-3, first=0.0)
    assert lines.offsets[0] == -0.02 and len(lines) == 11  # -20 … +20 mm, both edges included
    np.testing.assert_allclose(np.diff(lines.offsets), 4e-3, atol=1e-15)
    for k in (0, 10):  # the lines on the edges lie on the boundary, which counts as inside
        np.testing.assert_array_equal(lines.spans(k), [[-0.02, 0.02]])
    shifted = parallel_lines(SQUARE, 4e-3, first=1e-3)
    assert shifted.offsets[0] == pytest.approx(-0.019) and len(shifted) == 10
    assert len(parallel_lines(SQUARE, 4e-3, first=0.05)) == 0  # past the region's width
    # 0.1 * 3 rounds to 0.30000000000000004, past the far edge at 0.3: still on it.
    lines = parallel_lines(box(0.0, 0.0, 1.0, 0.3), 0.1, first=0.0)
    assert len(lines) == 4 and lines.offsets[3] > 0.3
    np.testing.assert_array_equal(lines.spans(3), [[0.0, 1.0]])


def test_along_x_the_coordinates_are_x_and_y_to_the_last_bit():
    lines = parallel_lines(box(-0.017, -0.0123, 0.0171, 0.0119), 5e-3, first=0.0)
    u = np.linspace(-0.017, 0.0171, 7)
    xy = lines.points(u, lines.offsets[2])
    np.testing.assert_array_equal(xy[:, 0], u)
    np.testing.assert_array_equal(xy[:, 1], lines.offsets[2])
    np.testing.assert_array_equal(lines.spans(1), [[-0.017, 0.0171]])


@pytest.mark.parametrize("angle", [0.0, 0.4, math.pi / 2, -2.0])
def test_lines_run_along_the_angle_spacing_apart(angle):
    lines = parallel_lines(SQUARE, 2.5e-3, angle=angle)
    d, n = lines.direction, lines.normal
    np.testing.assert_allclose(d, [math.cos(angle), math.sin(angle)], atol=1e-15)
    assert d @ n == pytest.approx(0.0, abs=1e-15) and d[0] * n[1] - d[1] * n[0] == pytest.approx(
        1.0
    )
    pieces = [lines.segments(k) for k in range(len(lines))]
    for k, seg in enumerate(pieces):
        assert seg.shape == (1, 2, 2)  # a square cuts every line once
        a, b = seg[0]
        along = (b - a) / np.linalg.norm(b - a)
        np.testing.assert_allclose(along, d, atol=1e-9)  # in order along the direction
        np.testing.assert_allclose([a @ n, b @ n], lines.offsets[k], atol=1e-15)
        assert SQUARE.buffer(1e-12).contains(LineString([a, b]))
    # Neighbours are `spacing` apart measured across the lines, whatever the angle.
    np.testing.assert_allclose(np.diff(lines.offsets), 2.5e-3, atol=1e-15)


def test_lines_are_clipped_to_a_disc():
    disc = Point(0.001, -0.002).buffer(0.01, quad_segs=256)
    lines = parallel_lines(disc, 2e-3, angle=0.3)
    centre = np.array([0.001, -0.002])
    for k in range(len(lines)):
        ((u0, u1),) = lines.spans(k)
        v = lines.offsets[k] - centre @ lines.normal
        assert (u1 - u0) / 2 == pytest.approx(math.sqrt(0.01**2 - v**2), rel=1e-4)
        assert (u0 + u1) / 2 == pytest.approx(centre @ lines.direction, abs=1e-7)


def test_a_hole_or_a_gap_splits_a_line():
    ring = SQUARE.difference(box(-0.005, -0.005, 0.005, 0.005))
    lines = parallel_lines(ring, 2e-3)
    for k in range(len(lines)):
        spans = lines.spans(k)
        through_hole = abs(lines.offsets[k]) < 0.005
        assert len(spans) == (2 if through_hole else 1)
        if through_hole:
            np.testing.assert_allclose(spans, [[-0.02, -0.005], [0.005, 0.02]], atol=1e-15)
    two = MultiPolygon([box(-0.02, -0.01, -0.01, 0.01), box(0.0, -0.01, 0.02, 0.005)])
    lines = parallel_lines(two, 2e-3, first=1e-3)
    assert [len(lines.spans(k)) for k in range(len(lines))] == [2] * 8 + [1] * 2


def test_the_margin_shrinks_the_region():
    lines = parallel_lines(SQUARE, 2e-3, margin=3e-3, first=0.0)
    assert lines.offsets[0] == -0.017 and lines.extent == (-0.017, 0.017)
    assert lines.region.equals(box(-0.017, -0.017, 0.017, 0.017))
    with pytest.raises(ValueError, match=r"^margin: must leave part of the region"):
        parallel_lines(SQUARE, 2e-3, margin=0.02)


def test_bands_contain_their_lines_and_rows_average_to_them():
    lines = parallel_lines(SQUARE, 3e-3, angle=0.7)
    n = len(lines)
    assert n == 18  # the square is 40 (cos 0.7 + sin 0.7) = 56.4 mm wide across the lines
    on_line = lines.points(np.zeros(n), lines.offsets)
    np.testing.assert_array_equal(lines.band(on_line), np.arange(n))
    edge = lines.points(0.0, lines.start + 3e-3 * np.array([-0.5, n + 0.5]))
    np.testing.assert_array_equal(lines.band(edge), [-1, n])  # outside the bands
    rows = lines.band_rows(4)
    assert rows.shape == (n, 4)
    np.testing.assert_allclose(rows.mean(axis=1), lines.offsets, atol=1e-15)
    in_band = lines.band(lines.points(0.0, rows.ravel()))
    np.testing.assert_array_equal(in_band, np.repeat(np.arange(n), 4))


def test_samples_cover_each_piece_at_most_a_step_apart():
    lines = parallel_lines(SQUARE.difference(box(-0.005, -0.005, 0.005, 0.005)), 2e-3)
    k = len(lines) // 2
    runs = lines.samples(k, 0.7e-3)
    assert len(runs) == 2
    for run, (u0, u1) in zip(runs, lines.spans(k), strict=True):
        u = run @ lines.direction
        assert u[0] == u0 and u[-1] == u1 and len(run) == sample_count(u1 - u0, 0.7e-3)
        gaps = np.diff(u)
        np.testing.assert_allclose(gaps, gaps[0], rtol=1e-9)
        assert gaps.max() <= 0.7e-3


def test_sample_count_covers_the_length_without_a_sample_for_rounding():
    assert sample_count(0.0, 1e-3) == 2
    assert sample_count(1e-3, 1e-3) == 2
    assert sample_count(1.5e-3, 1e-3) == 3
    # 0.034 / 2e-6 is 17000.000000000004 in floating point: still 17000 steps.
    assert sample_count(0.034, 1e-3 * 2e-3) == 17001


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: parallel_lines(Polygon(), 1e-3), "region"),
        (lambda: parallel_lines(Polygon([(0, 0), (1, 1), (1, 0), (0, 1)]), 1e-3), "region"),
        (lambda: parallel_lines(LineString([(0, 0), (1, 0)]), 1e-3), "region"),
        (lambda: parallel_lines([[0, 0], [1, 0], [math.nan, 1]], 1e-3), "region"),
        (lambda: parallel_lines([[0, 0], [1, 0], [2, 0]], 1e-3), "region"),
        (lambda: parallel_lines(SQUARE, 0.0), "spacing"),
        (lambda: parallel_lines(SQUARE, 1e-3, angle=math.nan), "angle"),
        (lambda: parallel_lines(SQUARE, 1e-3, margin=-1e-3), "margin"),
        (lambda: parallel_lines(SQUARE, 1e-3, first=-1e-3), "first"),
        (lambda: parallel_lines(SQUARE, 1e-2).spans(4), "k"),
        (lambda: parallel_lines(SQUARE, 1e-2).spans(-1), "k"),
        (lambda: parallel_lines(SQUARE, 1e-2).band_rows(0), "rows"),
        (lambda: parallel_lines(SQUARE, 1e-2).band(np.zeros(3)), "xy"),
        (lambda: parallel_lines(SQUARE, 1e-2).samples(0, 0.0), "step"),
        (lambda: sample_count(-1.0, 1e-3), "length"),
    ],
)
def test_bad_input_raises_value_errors_naming_the_argument(call, name):
    with pytest.raises(ValueError, match=rf"^{name}: "):
        call()
