"""Tissue contact model of the 2 mm ball probe: normal force, inclusions, friction, relaxation.

The equations, their sources, the calibration and the FEM check are in docs/contact-model.md; in
short, the quasi-static normal force at indentation ``delta`` of the ball (radius R) at (x, y) is

    F_e = E_eff(x, y, a) / (1 - nu^2) * Gamma(delta) * psi(delta / R) * S(eps_r) * Phi(a / h)

* ``Gamma``: Sneddon's exact linear solution for a rigid sphere (not the paraboloid of Hertz), so
  the force goes from Hertz at small delta to the flat-punch slope ``2 E* R`` as the contact radius
  approaches R; ``psi`` is the finite-strain correction of a neo-Hookean half space, a quadratic
  fitted to our finite-strain FEM (tools/fem_large_indentation.py) over the depths it converged
  on and held constant deeper.
* ``S``: the tissue law's compressive secant modulus relative to neo-Hookean at Tabor's
  representative strain ``eps_r = 0.2 sqrt(delta / R)`` (1 for neo-Hookean).
* ``Phi``: Dimitriadis et al. (Biophys. J. 2002) bonded-layer factor for a layer of thickness h on a
  rigid base, with a = sqrt(R delta).
* ``E_eff``: the geometric mean of the modulus field weighted by the strain-energy density of the
  Hertz contact of radius a (Huber's closed-form stress field), the first-order exact sensitivity of
  the indentation stiffness to a local change of modulus. Precomputed per phantom on an (x, y) grid
  for a few contact radii and interpolated at run time.

On top: quasi-linear viscoelastic relaxation (Prony series on the elastic force, recursive, O(1) per
step) and regularised Coulomb plus viscous friction against the tangential velocity.

The probe position passed to `ContactModel.force` is the CENTRE of the ball, in the phantom frame.
The closed-form laws live in :mod:`rmis.plant.indentation` and are re-exported here.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import fftconvolve

from rmis._validate import non_negative, number, positive
from rmis.plant.indentation import (
    LARGE_DEFORMATION,
    bonded_layer_factor,
    depth_layer_edges,
    hertz_energy_density,
    hertz_force,
    homogeneous_force,
    sneddon_sphere,
    stress_bulb_kernel,
)
from rmis.plant.phantom import Phantom

__all__ = [
    "LARGE_DEFORMATION",
    "ContactModel",
    "ContactParams",
    "bonded_layer_factor",
    "hertz_energy_density",
    "hertz_force",
    "homogeneous_force",
    "sneddon_sphere",
]

# --------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class ContactParams:
    """Settings of the contact model (SI units).

    probe_radius: ball radius (m). friction: Coulomb coefficient, None = the phantom material's.
    viscous_damping: tangential viscous coefficient c (N s/m), force c |v_t| against v_t.
    stick_velocity: tanh regularisation speed of the friction direction (m/s).
    relaxation_enabled, relaxation_g, relaxation_tau: Prony series of the normalised relaxation
    function G(t) = 1 - sum g_i (1 - exp(-t / tau_i)); the elastic law is the long-term response.
    inclusions: account for buried tumours (else the tissue is homogeneous).
    table_spacing: lateral pitch of the effective-modulus tables (m).
    bulb_extent: truncation radius of the stress bulb in contact radii.
    contact_radii: contact radii (m) at which the effective-modulus table is built.
    """

    probe_radius: float = 1e-3
    friction: float | None = None
    viscous_damping: float = 1.0
    stick_velocity: float = 1e-4
    relaxation_enabled: bool = True
    relaxation_g: tuple[float, ...] = (0.15,)
    relaxation_tau: tuple[float, ...] = (2.0,)
    inclusions: bool = True
    table_spacing: float = 0.25e-3
    bulb_extent: float = 12.0
    contact_radii: tuple[float, ...] = (0.2e-3, 0.35e-3, 0.5e-3, 0.7e-3, 1.0e-3, 1.4e-3, 2.0e-3)

    def __post_init__(self) -> None:
        # Option tables are read from text: a string here is a mistake, not a number (strict).
        def check(name: str, rule: Callable[..., float]) -> None:
            object.__setattr__(self, name, rule(getattr(self, name), name, strict=True))

        for name in ("probe_radius", "stick_velocity", "table_spacing", "bulb_extent"):
            check(name, positive)
        check("viscous_damping", non_negative)
        if self.friction is not None:
            check("friction", non_negative)
        g = tuple(
            non_negative(x, f"relaxation_g[{i}]", strict=True)
            for i, x in enumerate(self.relaxation_g)
        )
        tau = tuple(
            positive(x, f"relaxation_tau[{i}]", strict=True)
            for i, x in enumerate(self.relaxation_tau)
        )
        if len(g) != len(tau):
            raise ValueError(
                "relaxation_g: must have as many terms as relaxation_tau, "
                f"got {len(g)} and {len(tau)}"
            )
        if sum(g) >= 1.0:
            raise ValueError(f"relaxation_g: must sum below 1, got {g!r}")
        radii = tuple(
            positive(r, f"contact_radii[{i}]", strict=True)
            for i, r in enumerate(self.contact_radii)
        )
        if len(radii) < 2 or list(radii) != sorted(set(radii)):
            raise ValueError(
                f"contact_radii: must be at least two increasing values, got {radii!r}"
            )
        object.__setattr__(self, "relaxation_g", g)
        object.__setattr__(self, "relaxation_tau", tau)
        object.__setattr__(self, "contact_radii", radii)


# --------------------------------------------------------------------------- lookup grids


class _Grid:
    """Layers of values on a regular (x, y) grid as flat float arrays; bilinear float lookups."""

    __slots__ = ("layers", "nx", "ny", "step", "x0", "y0")

    def __init__(self, x0: float, y0: float, step: float, layers: Sequence[np.ndarray]):
        self.x0, self.y0, self.step = float(x0), float(y0), float(step)
        self.nx, self.ny = layers[0].shape
        # array('d') indexes to plain floats as fast as a list, at a third of a list's memory.
        self.layers = [
            array("d", np.ascontiguousarray(v, dtype=np.float64).ravel()) for v in layers
        ]

    def locate(self, x: float, y: float) -> tuple[int, float, float] | None:
        fx = (x - self.x0) / self.step
        fy = (y - self.y0) / self.step
        ix = math.floor(fx)
        iy = math.floor(fy)
        if ix < 0 or iy < 0 or ix >= self.nx - 1 or iy >= self.ny - 1:
            return None
        return ix * self.ny + iy, fx - ix, fy - iy

    def value(self, layer: int, cell: tuple[int, float, float]) -> float:
        k, u, v = cell
        g = self.layers[layer]
        ny = self.ny
        a = g[k] + (g[k + ny] - g[k]) * u
        b = g[k + 1] + (g[k + ny + 1] - g[k + 1]) * u
        return a + (b - a) * v


# --------------------------------------------------------------------------- model


class ContactModel:
    """Force of the tissue on the ball probe; see the module docstring.

    After each `force` call: ``in_contact`` (the tissue pushes on the probe), ``depth``
    (indentation, m), ``normal`` (unit surface normal under the probe, a tuple) and
    ``normal_force_magnitude`` (N, relaxation included). The effective-modulus tables of the
    phantom's tumours are built on the first query that needs them.
    """

    def __init__(self, phantom: Phantom, params: ContactParams | None = None) -> None:
        params = ContactParams() if params is None else params
        if not isinstance(params, ContactParams):
            raise ValueError(f"params: must be ContactParams, got {type(params).__name__}")
        self.phantom = phantom
        self.params = params
        material = phantom.material
        self.material = material
        self.thickness = float(phantom.thickness)
        positive(self.thickness, "phantom.thickness")
        self._radius = params.probe_radius
        self._mu = material.friction if params.friction is None else params.friction
        self._c = params.viscous_damping
        self._vs = params.stick_velocity
        self._nu = material.poisson_ratio
        self._e_tissue = material.youngs_modulus
        self._build_force_table()
        # Prony terms relative to the long-term (elastic-law) force: k_i = g_i / (1 - sum g).
        g_inf = 1.0 - sum(params.relaxation_g)
        self._prony = (
            [
                (gi / g_inf, ti)
                for gi, ti in zip(params.relaxation_g, params.relaxation_tau, strict=True)
            ]
            if params.relaxation_enabled
            else []
        )
        # The surface's scalar fast path (plain floats, no numpy) keeps a tick within budget.
        self._height_normal_at = phantom.surface.height_normal_at
        self._modulus: _Grid | None = None
        self._modulus_built = not params.inclusions or not phantom.tumours
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget the viscoelastic history (a fresh, relaxed tissue)."""
        self._q = [0.0] * len(self._prony)
        self._fe_prev = 0.0
        self.in_contact = False
        self.depth = 0.0
        self.normal = (0.0, 0.0, 1.0)
        self.normal_force_magnitude = 0.0

    # ------------------------------------------------------------------ homogeneous law table

    def _build_force_table(self) -> None:
        r = self._radius
        # F_e / (E_tissue * delta^1.5) on a uniform grid in delta; past it, the exact (vector) law.
        self._d_step = r / 200.0
        self._d_max = 6.0 * r
        d = np.arange(1, round(self._d_max / self._d_step) + 1) * self._d_step
        f = homogeneous_force(d, self.material, r, None) / self._e_tissue
        ratio = np.concatenate([[f[0] / d[0] ** 1.5], f / d**1.5])
        ratio[0] = 2.0 * ratio[1] - ratio[2]  # linear extrapolation to delta = 0
        self._f_ratio = ratio.tolist()
        # Bonded-layer factor as a function of a on a uniform grid (thickness is per phantom).
        self._a_step = r / 100.0
        a = np.arange(0, round(math.sqrt(r * self._d_max) / self._a_step) + 2) * self._a_step
        self._phi = [bonded_layer_factor(float(ai), self.thickness, self._nu) for ai in a]

    def _elastic_unit(self, delta: float) -> float:
        """Homogeneous elastic force per unit tissue modulus (N/Pa), with the layer factor."""
        fx = delta / self._d_step
        i = int(fx)
        if i < len(self._f_ratio) - 1:
            g = self._f_ratio
            ratio = g[i] + (g[i + 1] - g[i]) * (fx - i)
            f = ratio * delta * math.sqrt(delta)
        else:
            f = float(homogeneous_force(delta, self.material, self._radius, None)) / self._e_tissue
        a = math.sqrt(self._radius * delta)
        fa = a / self._a_step
        j = int(fa)
        if j < len(self._phi) - 1:
            p = self._phi
            phi = p[j] + (p[j + 1] - p[j]) * (fa - j)
        else:
            phi = bonded_layer_factor(a, self.thickness, self._nu)
        return f * phi

    # ------------------------------------------------------------------ inclusions table

    def _build_modulus_table(self) -> None:
        self._modulus_built = True
        ph = self.phantom
        p = self.params
        s = p.table_spacing
        radii = p.contact_radii
        extent = p.bulb_extent
        margin = extent * radii[-1] + 2 * s
        boxes = [t.outline().bounds for t in ph.tumours]
        tx0 = min(b[0] for b in boxes)
        ty0 = min(b[1] for b in boxes)
        tx1 = max(b[2] for b in boxes)
        ty1 = max(b[3] for b in boxes)
        # Source grid: tumour bounding box (only there does ln E differ from the tissue's).
        sx = np.arange(math.floor(tx0 / s) - 1, math.ceil(tx1 / s) + 2) * s
        sy = np.arange(math.floor(ty0 / s) - 1, math.ceil(ty1 / s) + 2) * s
        xy = np.stack(np.meshgrid(sx, sy, indexing="ij"), axis=-1).reshape(-1, 2)
        h = np.asarray(ph.surface.height(xy), dtype=np.float64)
        t_max = min(self.thickness, extent * radii[-1])
        edges = depth_layer_edges(t_max, s)
        loge = np.zeros((len(edges) - 1, len(xy)))
        # Each tumour's vertical column over every pixel culls the voxels it can touch and gives
        # the fraction of each depth layer it fills (anti-aliasing the tumour's top and bottom);
        # the modulus itself comes from the phantom at a point inside that overlap, so where
        # tumours overlap the phantom's own rule decides.
        z_hi = h[None, :] - edges[:-1, None]  # top of each layer in every column
        z_lo = h[None, :] - edges[1:, None]
        for t in ph.tumours:
            top, bot = (np.asarray(v, dtype=np.float64) for v in t.column(xy))
            with np.errstate(invalid="ignore"):
                over = np.minimum(z_hi, top[None, :]) - np.maximum(z_lo, bot[None, :])
            hit = np.isfinite(over) & (over > 0.0)
            if not np.any(hit):
                continue
            m_idx, c_idx = np.nonzero(hit)
            zq = 0.5 * (np.minimum(z_hi, top[None, :])[hit] + np.maximum(z_lo, bot[None, :])[hit])
            pts = np.column_stack([xy[c_idx, 0], xy[c_idx, 1], zq])
            e = np.asarray(ph.modulus_at(pts), dtype=np.float64)
            ok = np.isfinite(e) & (e > 0.0)
            frac = over[hit] / (z_hi - z_lo)[hit]
            np.add.at(
                loge,
                (m_idx[ok], c_idx[ok]),
                frac[ok] * np.log(e[ok] / self._e_tissue),
            )
        layers = loge.reshape(len(edges) - 1, len(sx), len(sy))
        # Output grid: the source grid grown by the largest bulb.
        pad = math.ceil(margin / s)
        out_shape = (len(sx) + 2 * pad, len(sy) + 2 * pad)
        needed = np.any(layers != 0.0, axis=(1, 2))
        levels = []
        for a in radii:
            kernels = stress_bulb_kernel(a, s, edges, self.thickness, self._nu, extent, needed)
            acc = np.zeros(out_shape)
            for m, k in kernels.items():
                half = k.shape[0] // 2
                conv = fftconvolve(layers[m], k[::-1, ::-1], mode="full")
                o = pad - half
                acc[o : o + conv.shape[0], o : o + conv.shape[1]] += conv
            levels.append(acc)
        self._modulus = _Grid(sx[0] - pad * s, sy[0] - pad * s, s, levels)
        self._radii = list(radii)

    def _log_modulus_ratio(self, x: float, y: float, a: float) -> float:
        if not self._modulus_built:
            self._build_modulus_table()
        grid = self._modulus
        if grid is None:
            return 0.0
        cell = grid.locate(x, y)
        if cell is None:
            return 0.0
        radii = self._radii
        if a <= radii[0]:
            return grid.value(0, cell)
        if a >= radii[-1]:
            return grid.value(len(radii) - 1, cell)
        k = 0
        while radii[k + 1] < a:
            k += 1
        w = (a - radii[k]) / (radii[k + 1] - radii[k])
        return (1.0 - w) * grid.value(k, cell) + w * grid.value(k + 1, cell)

    # ------------------------------------------------------------------ public queries

    def effective_modulus(self, x: float, y: float, depth: float) -> float:
        """Stress-bulb weighted modulus (Pa) under a contact at (x, y) of indentation `depth`."""
        x, y, depth = number(x, "x"), number(y, "y"), number(depth, "depth")
        if depth <= 0.0:
            return self._e_tissue
        return self._e_tissue * math.exp(
            self._log_modulus_ratio(x, y, math.sqrt(self._radius * depth))
        )

    def normal_force(self, depth: float, x: float = 0.0, y: float = 0.0) -> float:
        """Quasi-static (long-term) elastic normal force (N) at indentation `depth` at (x, y)."""
        x, y, depth = number(x, "x"), number(y, "y"), number(depth, "depth")
        if depth <= 0.0:
            return 0.0
        return self.effective_modulus(x, y, depth) * self._elastic_unit(depth)

    def force(
        self, tip: Sequence[float] | np.ndarray, velocity: Sequence[float] | np.ndarray, dt: float
    ) -> np.ndarray:
        """Force ON THE PROBE (N, phantom frame) with the ball centre at `tip` moving at `velocity`.

        Advances the viscoelastic state by `dt` (s). Zero out of contact.
        """
        # The checks are written out: this runs at 500 Hz, where a call per value would show.
        # ndarray.tolist() hands back plain floats in one call, far cheaper than indexing.
        if type(tip) is np.ndarray:
            tip = tip.tolist()
        if type(velocity) is np.ndarray:
            velocity = velocity.tolist()
        try:
            x, y, z = tip
            x, y, z = float(x), float(y), float(z)
        except (TypeError, ValueError):
            raise ValueError(f"tip: must be a 3-vector of numbers, got {tip!r}") from None
        try:
            vx, vy, vz = velocity
            vx, vy, vz = float(vx), float(vy), float(vz)
        except (TypeError, ValueError):
            raise ValueError(f"velocity: must be a 3-vector of numbers, got {velocity!r}") from None
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            raise ValueError(f"tip: must be finite, got {(x, y, z)}")
        if not (math.isfinite(vx) and math.isfinite(vy) and math.isfinite(vz)):
            raise ValueError(f"velocity: must be finite, got {(vx, vy, vz)}")
        dt = float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt: must be > 0 and finite, got {dt}")
        r = self._radius
        fe = 0.0
        h, nx, ny, nz = self._height_normal_at(x, y)
        delta = 0.0
        if not math.isfinite(h):  # off the footprint: no tissue under the probe
            nx, ny, nz = 0.0, 0.0, 1.0
        else:
            d = (z - h) * nz  # centre's distance from the tangent plane below it
            if nz < 0.95 and d < r:
                # On a steep flank the point below the centre is not the closest one: look again
                # where the first estimate says the contact is.
                px, py = x - d * nx, y - d * ny
                h2, nx2, ny2, nz2 = self._height_normal_at(px, py)
                if math.isfinite(h2):
                    nx, ny, nz = nx2, ny2, nz2
                    d = (x - px) * nx + (y - py) * ny + (z - h2) * nz
            delta = r - d
            if delta > 0.0:
                a = math.sqrt(r * delta)
                log_ratio = self._log_modulus_ratio(x, y, a) if self.params.inclusions else 0.0
                fe = self._e_tissue * math.exp(log_ratio) * self._elastic_unit(delta)
        # Quasi-linear viscoelasticity: each Prony term follows the elastic force's increments
        # with its own memory (exact for a force linear within the step).
        fn = fe
        dfe = fe - self._fe_prev
        q = self._q
        for i, (k, tau) in enumerate(self._prony):
            x_ = dt / tau
            decay = math.exp(-x_)
            q[i] = decay * q[i] + k * (1.0 - decay) / x_ * dfe
            fn += q[i]
        self._fe_prev = fe
        if fe <= 0.0 or fn <= 0.0:
            # The tissue cannot pull the probe: a lagging (relaxing) surface just loses contact.
            self.in_contact = False
            self.depth = max(delta, 0.0)
            self.normal = (nx, ny, nz)
            self.normal_force_magnitude = 0.0
            return np.zeros(3)
        self.in_contact = True
        self.depth = delta
        self.normal = (nx, ny, nz)
        self.normal_force_magnitude = fn
        # Tangential velocity of the probe relative to the (static) tissue surface.
        vn = vx * nx + vy * ny + vz * nz
        tx, ty, tz = vx - vn * nx, vy - vn * ny, vz - vn * nz
        speed = math.sqrt(tx * tx + ty * ty + tz * tz)
        fx, fy, fz = fn * nx, fn * ny, fn * nz
        if speed > 0.0:
            mag = self._mu * fn * math.tanh(speed / self._vs) + self._c * speed
            k = -mag / speed
            fx += k * tx
            fy += k * ty
            fz += k * tz
        return np.array((fx, fy, fz))
