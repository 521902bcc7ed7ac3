"""Synthetic sweep-palpation data with a known answer, for demos, tests and benchmarks.

The force model is deliberately simple — a baseline plus a Gaussian bump of extra force over
each tumour, plus sensor noise — because its job is to give the force-map kernels data with the
geometry of a real raster sweep and known modes. The physically modelled force comes from the
test plant (``rmis.plant``).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from rmis._validate import integer, non_negative, positive


@dataclass(frozen=True)
class Bump:
    """Extra force ``amplitude`` (N) over a tumour centred at ``center`` (m), spread ``sigma``."""

    center: tuple[float, float]
    amplitude: float = 0.15
    sigma: float = 0.004


@dataclass(frozen=True)
class SweepData:
    xy: np.ndarray  # (N, 2) sample positions (m)
    force: np.ndarray  # (N,) normal force (N)
    bumps: tuple[Bump, ...] = field(default=())


DEFAULT_BUMPS = (
    Bump((-0.008, 0.007)),
    Bump((0.009, 0.004), amplitude=0.12),
    Bump((0.0, -0.010), amplitude=0.18, sigma=0.0035),
)


def bump_force(
    xy: ArrayLike, bumps: Iterable[Bump] = DEFAULT_BUMPS, baseline: float = 0.3
) -> np.ndarray:
    """Noise-free force at positions ``xy`` (..., 2)."""
    p = np.asarray(xy, dtype=float)
    f = np.full(p.shape[:-1], baseline)
    for b in bumps:
        d2 = (p[..., 0] - b.center[0]) ** 2 + (p[..., 1] - b.center[1]) ** 2
        f = f + b.amplitude * np.exp(-d2 / (2 * b.sigma**2))
    return f


def raster_sweep(
    bumps: Iterable[Bump] = DEFAULT_BUMPS,
    size: float = 0.04,
    line_spacing: float = 0.002,
    samples_per_line: int = 1000,
    noise_std: float = 0.003,
    jitter_std: float = 20e-6,
    seed: int | np.random.Generator = 0,
) -> SweepData:
    """A boustrophedon raster over a ``size`` × ``size`` square centred at the origin.

    ``noise_std`` is the force sensor's noise (N), ``jitter_std`` the robot's tracking error
    (m), both Gaussian.
    """
    bumps = tuple(bumps)
    size = positive(size, "size")
    line_spacing = positive(line_spacing, "line_spacing")
    if line_spacing > size:
        raise ValueError(f"line_spacing: must be <= size ({size:g}), got {line_spacing:g}")
    samples_per_line = integer(samples_per_line, "samples_per_line", 2)
    noise_std = non_negative(noise_std, "noise_std")
    jitter_std = non_negative(jitter_std, "jitter_std")
    rng = np.random.default_rng(seed)
    n_lines = int(np.floor(size / line_spacing + 1e-9))
    ys = (np.arange(n_lines) - (n_lines - 1) / 2) * line_spacing
    xs = np.linspace(-size / 2, size / 2, samples_per_line)
    rows = [
        np.column_stack([xs if k % 2 == 0 else xs[::-1], np.full_like(xs, y)])
        for k, y in enumerate(ys)
    ]
    xy = np.concatenate(rows) + rng.normal(0.0, jitter_std, (n_lines * samples_per_line, 2))
    force = bump_force(xy, bumps) + rng.normal(0.0, noise_std, len(xy))
    return SweepData(xy=xy, force=force, bumps=bumps)
