"""TL-2 edge detection on force profiles (rmis.palpation.edges)."""

from __future__ import annotations

import numpy as np
import pytest

from rmis.palpation import edge_scan_paths
from rmis.palpation.edges import EDGE_METHODS, detect_edge, locate_edges, logistic4
from rmis.plant import SphereCap

NOISE = 0.003  # N, the plant's sensor noise
MID = 4.1e-3


def profile(seed, amplitude=-0.05, mid=MID, width=0.6e-3, n=4000, noise=NOISE, span=8e-3):
    """A stiff tumour's edge scanned from inside out: the force falls across `mid`."""
    rng = np.random.default_rng(seed)
    length = rng.uniform(0.0, span, n)
    force = logistic4(length, 0.3, amplitude, mid, width) + rng.normal(0.0, noise, n)
    return length, force


@pytest.mark.parametrize("method", EDGE_METHODS)
def test_known_midpoint_under_noise(method):
    # 4,000 samples (8 mm at 1 mm/s and 500 Hz), a 50 mN step, 3 mN noise: every method finds
    # the midpoint within 0.1 mm, and its σ is honest (the scatter over seeds matches it).
    found, sigmas = [], []
    for seed in range(12):
        fit = detect_edge(*profile(seed), method=method)
        assert fit.accepted, fit.reason
        assert fit.method == method and fit.sign == -1 and fit.amplitude < 0
        assert abs(fit.length - MID) < 0.1e-3
        found.append(fit.length)
        sigmas.append(fit.sigma)
    scatter, sigma = np.std(found), np.mean(sigmas)
    assert 0.4 * sigma < scatter < 2.5 * sigma
    assert abs(np.mean(found) - MID) < 3 * sigma


@pytest.mark.parametrize("method", EDGE_METHODS)
def test_soft_tumour_rising_step(method):
    # A soft tumour scanned from inside out: the force rises across the edge.
    fit = detect_edge(*profile(7, amplitude=0.03, mid=3.0e-3, width=0.8e-3), method=method)
    assert fit.accepted, fit.reason
    assert fit.sign == 1 and fit.amplitude > 0
    assert abs(fit.length - 3.0e-3) < 0.15e-3


def test_sigmoid_parameters_and_curve():
    fit = detect_edge(*profile(3, noise=1e-4))
    c, a, m, w = fit.params
    assert (c, a, m, w) == pytest.approx((0.3, -0.05, MID, 0.6e-3), rel=2e-3, abs=2e-5)
    assert fit.r2 > 0.999
    np.testing.assert_allclose(fit.curve_f, logistic4(fit.curve_l, c, a, m, w))
    assert fit.noise == pytest.approx(1e-4, rel=0.1)


def test_edge_fraction_moves_the_edge_toward_the_foot():
    # q = 0.2 of the step counted from the outside: L = m + w ln(4), outward of the midpoint.
    args = profile(3, noise=1e-4)
    mid = detect_edge(*args)
    foot = detect_edge(*args, edge_fraction=0.2)
    _, _, m, w = foot.params
    assert foot.length == pytest.approx(m + w * np.log(4.0), rel=1e-12)
    assert foot.length == pytest.approx(MID + 0.6e-3 * np.log(4.0), abs=5e-6)
    assert foot.sigma > mid.sigma  # the width's uncertainty adds to the midpoint's
    # Counted from the outside whichever way the force steps (a soft tumour rises).
    rising = detect_edge(*profile(3, amplitude=0.05, noise=1e-4), edge_fraction=0.2)
    assert rising.length == pytest.approx(MID + 0.6e-3 * np.log(4.0), abs=5e-6)
    with pytest.raises(ValueError, match="edge_fraction"):
        detect_edge(*args, edge_fraction=1.0)
    with pytest.raises(ValueError, match="edge_fraction"):
        detect_edge(*args, method="canny", edge_fraction=0.2)


def test_robust_loss_resists_outliers():
    length, force = profile(5)
    rng = np.random.default_rng(9)
    spikes = rng.choice(len(force), 80, replace=False)  # 2 % contact glitches of +0.2 N
    force[spikes] += 0.2
    robust = detect_edge(length, force, loss="soft_l1")
    plain = detect_edge(length, force, loss="linear")
    assert abs(robust.length - MID) < 0.05e-3
    assert abs(robust.length - MID) < abs(plain.length - MID)


def test_sparse_profile_still_works():
    # 17 points every 0.5 mm, as on a path planned at the default step.
    rng = np.random.default_rng(0)
    length = np.linspace(0, 8e-3, 17)
    force = logistic4(length, 0.3, -0.06, MID, 0.7e-3) + rng.normal(0, NOISE, 17)
    for method in EDGE_METHODS:
        fit = detect_edge(length, force, method=method)
        assert fit.accepted, (method, fit.reason)
        assert abs(fit.length - MID) < 0.4e-3


@pytest.mark.parametrize("method", EDGE_METHODS)
def test_flat_profile_is_rejected_with_a_reason(method):
    rng = np.random.default_rng(1)
    length = rng.uniform(0, 8e-3, 4000)
    force = 0.3 + rng.normal(0, NOISE, 4000)
    fit = detect_edge(length, force, method=method)
    assert not fit.accepted
    assert "step" in fit.reason and "noise" in fit.reason


@pytest.mark.parametrize("method", EDGE_METHODS)
@pytest.mark.parametrize("mid", [8.6e-3, -0.6e-3])
def test_edge_just_off_the_path_is_rejected(method, mid):
    # A strong step 0.6 mm beyond an end: only its flank is on the path. The smoothing methods'
    # gradient peaks inside the path there, which must not pass for an edge.
    fit = detect_edge(*profile(2, mid=mid, width=0.5e-3, amplitude=-0.2), method=method)
    assert not fit.accepted
    # Either the edge is placed off (or at the end of) the path, or too little of the step is
    # on it to count as one.
    assert "scanned range" in fit.reason or "step" in fit.reason


def test_quality_thresholds_are_options():
    args = profile(4, amplitude=-0.012)  # a 4 σ step: accepted at min_snr 3, not at 6
    assert detect_edge(*args, min_snr=3).accepted
    assert not detect_edge(*args, min_snr=6).accepted
    assert not detect_edge(*profile(4), max_sigma=1e-7).accepted


@pytest.mark.parametrize("at", ["probe", "surface"])
def test_locate_edges_maps_lengths_to_probe_or_surface_points(at):
    radius = 0.06
    cap = SphereCap((0.04, 0.04), radius=radius)
    t = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    outline = np.column_stack([0.006 * np.cos(t), 0.006 * np.sin(t)])
    plan = edge_scan_paths(cap, outline, 8, centroids=[(0, 0)])
    profiles = []
    for k, p in enumerate(plan.paths):
        lengths = p.coordinate_of(p.points)
        force = logistic4(lengths, 0.3, -0.05, 4e-3 + 0.1e-3 * k, 0.5e-3)
        profiles.append((lengths, force) if k != 3 else (lengths, np.full_like(lengths, 0.3)))
    edges = locate_edges(plan.paths, profiles, at=at)
    assert [e.path_index for e in edges] == [p.index for p in plan.paths]
    assert [e.accepted for e in edges] == [k != 3 for k in range(8)]
    (apex,), _ = cap.height_normal(np.zeros((1, 2)))
    centre = np.array([0.0, 0.0, apex - radius])
    for k, (e, p) in enumerate(zip(edges, plan.paths, strict=True)):
        if k == 3:
            assert np.isnan(e.position).all() or not e.accepted
            continue
        expected_xy = p.origin + (4e-3 + 0.1e-3 * k) * p.axis  # the surface point's top view
        # A sphere's normals are radial: the surface point above a probe point is on its ray
        # from the centre, depth farther out.
        r = e.position - centre
        below = p.depth if at == "probe" else 0.0
        assert radius - np.linalg.norm(r) == pytest.approx(below, abs=2e-6)
        surface_point = centre + r / np.linalg.norm(r) * radius
        np.testing.assert_allclose(surface_point[:2], expected_xy, atol=2e-6)
        if at == "probe":  # uphill (toward the apex) of the surface point
            assert np.linalg.norm(e.position[:2]) < np.linalg.norm(expected_xy) - 0.2e-3
        assert e.length == pytest.approx(4e-3 + 0.1e-3 * k, abs=1e-9)


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        ((np.arange(5.0), np.zeros(5)), {}, "at least 8"),
        ((np.arange(10.0), np.zeros(9)), {}, "force"),
        ((np.zeros(10), np.arange(10.0)), {}, "same path coordinate"),
        ((np.r_[np.arange(9.0), np.nan], np.zeros(10)), {}, "lengths"),
        ((np.arange(10.0), np.zeros(10)), dict(method="hough"), "method"),
        ((np.arange(10.0), np.zeros(10)), dict(loss="l2"), "loss"),
        ((np.arange(10.0), np.zeros(10)), dict(smoothing=0), "smoothing"),
        ((np.arange(10.0), np.zeros(10)), dict(max_sigma=-1), "max_sigma"),
    ],
)
def test_bad_input(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        detect_edge(*args, **kwargs)


def test_locate_edges_needs_one_profile_per_path():
    cap = SphereCap((0.04, 0.04), radius=0.06)
    plan = edge_scan_paths(cap, np.array([[5e-3, 0], [0, 5e-3], [-5e-3, 0], [0, -5e-3]]), 4)
    with pytest.raises(ValueError, match="profiles"):
        locate_edges(plan.paths, [])
    with pytest.raises(ValueError, match="pair"):
        locate_edges(plan.paths[:1], [np.zeros(10)])
    with pytest.raises(ValueError, match="at: "):
        locate_edges(plan.paths, [], at="tip")
