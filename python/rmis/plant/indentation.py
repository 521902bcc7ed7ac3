"""Closed-form indentation of a tissue layer by a rigid ball, and the stress bulb under it.

The homogeneous law (Sneddon's sphere, the finite-strain correction, the tissue law's secant
ratio and the bonded-layer factor) and the Hertz strain-energy density that weights the modulus
field; :mod:`rmis.plant.contact` builds its lookup tables from them. docs/contact-model.md has the
equations, their sources and the checks.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike

from rmis._validate import non_negative, positive
from rmis.plant.materials import Material

__all__ = [
    "LARGE_DEFORMATION",
    "bonded_layer_factor",
    "depth_layer_edges",
    "hertz_energy_density",
    "hertz_force",
    "homogeneous_force",
    "sneddon_sphere",
    "stress_bulb_kernel",
]

# Finite-strain correction of a neo-Hookean half space to Sneddon's linear sphere solution,
# psi(x) = 1 + c1 x + c2 x^2 for x = delta / R up to x_max (held at psi(x_max) deeper):
# (c1, c2, x_max), the least-squares fit that tools/fem_large_indentation.py prints (axisymmetric
# finite-strain FEM, frictionless spherical-tipped cylinder, ratio to the linear FEM on the same
# mesh). Neo-Hookean tissue softens relative to linear theory at depth; see docs/contact-model.md.
LARGE_DEFORMATION = (0.0012, -0.0317, 2.30)

# Tabor's representative strain of a spherical indentation, eps = 0.2 a / R (Johnson, Contact
# Mechanics, 1985, sec. 6.2), continued with a = sqrt(R delta) beyond a = R; capped inside the
# range of the calibration data (67 % compression).
_TABOR = 0.2
_MAX_REP_STRAIN = 0.6


# --------------------------------------------------------------------------- homogeneous law


def hertz_force(depth: float, youngs_modulus: float, poisson_ratio: float, radius: float) -> float:
    """Hertz force (N) of a rigid sphere on an elastic half space: 4/3 E* sqrt(R) delta^1.5."""
    if depth <= 0.0:
        return 0.0
    return 4.0 / 3.0 * youngs_modulus / (1.0 - poisson_ratio**2) * math.sqrt(radius) * depth**1.5


def sneddon_sphere(contact_radius: ArrayLike, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Sneddon's rigid-sphere indentation of a half space, parametric in the contact radius a < R.

    Returns ``(delta, F / E*)``: delta = a/2 ln((R+a)/(R-a)),
    F / E* = ((a^2 + R^2) ln((R+a)/(R-a)) - 2 a R) / 2. Hertz is its a << R limit.
    """
    a = np.asarray(contact_radius, dtype=np.float64)
    lg = np.log((radius + a) / (radius - a))
    return 0.5 * a * lg, 0.5 * ((a * a + radius * radius) * lg - 2.0 * a * radius)


def bonded_layer_factor(contact_radius: float, thickness: float, poisson_ratio: float) -> float:
    """Dimitriadis et al. (2002) correction for a layer bonded to a rigid base (>= 1).

    chi = a / h; the fourth-order polynomial in chi multiplies the half-space force. The
    polynomial is valid for chi up to about 1; beyond it the factor is continued linearly so it
    stays monotone (such thin layers are outside the model's claims).
    """
    positive(thickness, "thickness")
    non_negative(contact_radius, "contact_radius")
    nu = poisson_ratio
    alpha = -(1.2876 - 1.4678 * nu + 1.3442 * nu * nu) / (1.0 - nu)
    beta = (0.6387 - 1.0277 * nu + 1.5164 * nu * nu) / (1.0 - nu)
    pi = math.pi
    c1 = -2.0 * alpha / pi
    c2 = 4.0 * alpha * alpha / pi**2
    c3 = -8.0 / pi**3 * (alpha**3 + 4.0 * pi**2 / 15.0 * beta)
    c4 = 16.0 * alpha / pi**4 * (alpha**3 + 3.0 * pi**2 / 5.0 * beta)
    chi = contact_radius / thickness
    if chi <= 1.0:
        return 1.0 + chi * (c1 + chi * (c2 + chi * (c3 + chi * c4)))
    slope = c1 + 2.0 * c2 + 3.0 * c3 + 4.0 * c4
    return 1.0 + c1 + c2 + c3 + c4 + slope * (chi - 1.0)


def _law_ratio(material: Material, strain: np.ndarray) -> np.ndarray:
    """Secant modulus of `material` over that of a neo-Hookean of the same E, in compression."""
    lam = 1.0 - strain
    nh = (lam**-2 - lam) / (3.0 * np.maximum(strain, 1e-12))
    own = material.secant_modulus(strain) / material.youngs_modulus
    return np.where(strain > 1e-9, own / np.where(strain > 1e-9, nh, 1.0), 1.0)


def homogeneous_force(
    depth: ArrayLike,
    material: Material,
    radius: float = 1e-3,
    thickness: float | None = None,
) -> np.ndarray:
    """Quasi-static normal force (N) of the ball on a homogeneous layer, vectorised over `depth`.

    ``thickness=None`` is a half space (no bonded-layer correction).
    """
    radius = positive(radius, "radius")
    d = np.atleast_1d(np.asarray(depth, dtype=np.float64))
    if not np.all(np.isfinite(d)):
        raise ValueError("depth: must be finite")
    out = np.zeros_like(d)
    pos = d > 0.0
    if np.any(pos):
        dp = d[pos]
        estar = material.youngs_modulus / (1.0 - material.poisson_ratio**2)
        gamma = _sneddon_gamma(dp / radius) * radius**2  # F / E*
        eps = np.minimum(_TABOR * np.sqrt(dp / radius), _MAX_REP_STRAIN)
        c1, c2, x_max = LARGE_DEFORMATION
        x = np.minimum(dp / radius, x_max)
        f = estar * gamma * (1.0 + c1 * x + c2 * x * x)
        f *= _law_ratio(material, eps)
        if thickness is not None:
            a = np.sqrt(radius * dp)
            f *= np.array([bonded_layer_factor(ai, thickness, material.poisson_ratio) for ai in a])
        out[pos] = f
    return out if np.ndim(depth) else out[:1].reshape(())


@lru_cache(maxsize=1)
def _sneddon_table() -> tuple[np.ndarray, np.ndarray]:
    # Dimensionless (R = 1) Sneddon curve: delta and F / E* on a contact-radius grid dense near
    # a = 1, where delta grows logarithmically.
    s = np.concatenate(
        [np.linspace(0.0, 0.9, 400, endpoint=False), 1.0 - np.geomspace(0.1, 1e-9, 600)]
    )
    d, f = sneddon_sphere(s[1:], 1.0)
    return np.concatenate([[0.0], d]), np.concatenate([[0.0], f])


def _sneddon_gamma(x: np.ndarray) -> np.ndarray:
    """F / (E* R^2) of a unit sphere at dimensionless depth x = delta / R (any x >= 0)."""
    d, f = _sneddon_table()
    x = np.asarray(x, dtype=np.float64)
    # Interpolate F / x^1.5 (smooth, finite at 0) rather than F, whose x^1.5 onset linear
    # interpolation would distort at small depth; past the table the flat-punch asymptote holds.
    ratio = np.empty_like(d)
    ratio[1:] = f[1:] / d[1:] ** 1.5
    ratio[0] = 4.0 / 3.0
    inside = x <= d[-1]
    out = np.empty_like(x)
    out[inside] = np.interp(x[inside], d, ratio) * x[inside] ** 1.5
    out[~inside] = f[-1] + 2.0 * (x[~inside] - d[-1])
    return out


# --------------------------------------------------------------------------- stress bulb


def hertz_energy_density(rho: np.ndarray, t: np.ndarray, poisson_ratio: float) -> np.ndarray:
    """Strain-energy density of the Hertz contact of radius 1 with p0 = 1 and E = 1.

    `rho` and `t` are the radial distance and depth in units of the contact radius. Stresses are
    Huber's closed form (Johnson, Contact Mechanics, 1985, eq. 3.44 and its companions); the total
    over the half space is 2 pi^2 (1 - nu^2) / 15 = (2/5) F delta, which the tests check.
    """
    nu = poisson_ratio
    r = np.maximum(np.asarray(rho, dtype=np.float64), 1e-4)
    z = np.maximum(np.asarray(t, dtype=np.float64), 1e-9)
    aa = r * r + z * z - 1.0
    sq = np.sqrt(aa * aa + 4.0 * z * z)
    # u solves u^2 - aa u - z^2 = 0; the second form avoids cancellation under the contact.
    u = np.where(aa >= 0.0, 0.5 * (aa + sq), 2.0 * z * z / np.maximum(sq - aa, 1e-300))
    su = np.sqrt(u)
    zs = z / su
    zs3 = zs**3
    big = u * u + z * z
    atan = su * np.arctan(1.0 / su)
    edge = (1.0 - 2.0 * nu) / 3.0 / (r * r) * (1.0 - zs3)
    common = u * (1.0 - nu) / (1.0 + u)
    sz = -zs3 * u / big
    sr = edge + zs3 * u / big + zs * (common + (1.0 + nu) * atan - 2.0)
    st = -edge - zs * (2.0 * nu + common - (1.0 + nu) * atan)
    trz = -(r * z * z / big) * (su / (1.0 + u))
    return 0.5 * (
        sr * sr
        + st * st
        + sz * sz
        - 2.0 * nu * (sr * st + st * sz + sz * sr)
        + 2.0 * (1.0 + nu) * trz * trz
    )


def depth_layer_edges(t_max: float, spacing: float) -> np.ndarray:
    """Depth layer boundaries (m) of the stress bulb from the surface down to ``t_max``."""
    # Layers thin near the surface, where the energy density is highest (a tenth of the lateral
    # pitch), then 8 % of the depth, capped at four lateral pitches deep down.
    edges = [0.0]
    fine = 0.1 * spacing
    while edges[-1] < t_max:
        t = edges[-1]
        edges.append(t + min(max(fine, 0.08 * t), 4.0 * spacing))
    edges[-1] = t_max
    return np.asarray(edges)


def stress_bulb_kernel(
    a: float,
    spacing: float,
    edges: np.ndarray,
    thickness: float,
    nu: float,
    extent: float,
    needed: np.ndarray,
) -> dict[int, np.ndarray]:
    """Weights of the Hertz energy density of contact radius `a` per depth layer on the grid.

    Truncated at `extent` * a from the contact centre and at the base, and normalised to sum to
    one over all layers (what the truncation drops is redistributed, so a modulus that fills the
    whole bulb comes back exactly). Only the layers flagged in `needed` are rasterised: each is
    the layer's radial profile (two-point Gauss in depth) integrated over the pixels by
    sub-sampling, rescaled to the layer's exact share, which the radial integral gives.
    """
    r_max = extent * a
    t_lim = min(thickness, r_max)
    rho = np.linspace(0.0, r_max, 801)
    g = 0.5 / math.sqrt(3.0)
    profiles: list[np.ndarray] = []
    shares = np.zeros(len(edges) - 1)
    for m in range(len(edges) - 1):
        lo, hi = edges[m], min(edges[m + 1], t_lim)
        if hi <= lo:
            profiles.append(np.zeros_like(rho))
            continue
        dz = hi - lo
        prof = np.zeros_like(rho)
        for tz in (lo + dz * (0.5 - g), lo + dz * (0.5 + g)):
            w = hertz_energy_density(rho / a, np.full_like(rho, tz / a), nu)
            w[rho * rho + tz * tz > r_max * r_max] = 0.0
            prof += 0.5 * dz * w
        profiles.append(prof)
        shares[m] = np.trapezoid(prof * 2.0 * np.pi * rho, rho)
    total = shares.sum()
    if not total > 0.0:
        raise ValueError("internal: empty stress-bulb kernel")
    half = math.ceil(r_max / spacing)
    sub = 3 if a < 3.0 * spacing else 1
    offs = (np.arange(sub) + 0.5) / sub - 0.5
    ax = (np.arange(-half, half + 1)[:, None] + offs[None, :]).ravel() * spacing
    rr = np.sqrt(ax[:, None] ** 2 + ax[None, :] ** 2)
    n = 2 * half + 1
    out: dict[int, np.ndarray] = {}
    for m in np.nonzero(needed)[0].tolist():
        if m >= len(profiles) or shares[m] <= 0.0:
            continue
        k = np.interp(rr, rho, profiles[m], right=0.0).reshape(n, sub, n, sub).sum(axis=(1, 3))
        ks = k.sum()
        if ks > 0.0:
            out[int(m)] = k * (shares[m] / total / ks)
    return out
