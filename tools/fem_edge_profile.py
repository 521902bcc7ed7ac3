#!/usr/bin/env python
"""Independent finite-element reference for the contact model's response across a tumour edge.

A 3D linear-elastic FEM (scikit-fem, trilinear hexahedra with selective reduced integration so
that nu = 0.49 does not lock) of a tissue layer of thickness h bonded to a rigid base, with a stiff
(or soft) slab buried at depth d under the half-plane x > 0. A rigid ball of radius R indents it by
delta, frictionless and unilateral: the contact forces on the candidate surface nodes solve the
linear complementarity problem min 1/2 f'Cf - w'f, f >= 0, where C is the nodal compliance from one
factorisation and w the sphere's gap. The ball is swept along y = 0 across the edge; the half
model y >= 0 uses the symmetry plane.

For each case it compares the normalised force profile N(x) = (F(x) - F_tissue) / (F_tumour -
F_tissue) of the FEM with that of `rmis.plant.contact.ContactModel` on the same phantom, and prints
the RMS difference of N, the shift of the N = 0.5 edge location (mm), the 10-90 % transition widths
and the plateau contrasts F_tumour / F_tissue. It writes a PNG of the profiles.

Usage: tools/fem_edge_profile.py [--out docs/figures/fem_edge_profile.png] [--quick]

The factorisations use MKL PARDISO through pypardiso when it is installed (`pip install -e .[fem]`)
and fall back to SciPy's SuperLU without it (fine for --quick, slow at the default pitch).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.optimize import nnls
from scipy.sparse.linalg import splu

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))

from rmis.plant.contact import ContactModel, ContactParams, hertz_force
from rmis.plant.phantom import load_phantom


@dataclass(frozen=True)
class Case:
    label: str
    depth: float  # tumour top below the surface (m)
    modulus: float  # tumour modulus (Pa)
    delta: float = 1.0e-3  # indentation (m)


E_TISSUE = 30e3
NU = 0.49
RADIUS = 1e-3
THICKNESS = 0.015
SLAB_HEIGHT = 0.005
HALF_WIDTH = 0.020  # FEM domain: x in [-L, L], y in [0, L]


def graded(fine_lo: float, fine_hi: float, step: float, lo: float, hi: float, growth: float):
    """1D nodes: uniform `step` on [fine_lo, fine_hi], geometric growth out to [lo, hi]."""
    n = round((fine_hi - fine_lo) / step)
    core = list(np.linspace(fine_lo, fine_hi, n + 1))
    right, h, x = [], step, fine_hi
    while x < hi - 1e-12:
        h *= growth
        x = min(x + h, hi)
        if hi - x < 0.5 * h:
            x = hi
        right.append(x)
    left, h, x = [], step, fine_lo
    while x > lo + 1e-12:
        h *= growth
        x = max(x - h, lo)
        if x - lo < 0.5 * h:
            x = lo
        left.append(x)
    return np.array(sorted(set(left[::-1] + core + right)))


def z_nodes(step: float, fine_depth: float, breaks: list[float]) -> np.ndarray:
    """Nodes in z from -THICKNESS to 0 with the tumour's faces at `breaks` (depths, m)."""
    z = -graded(0.0, fine_depth, step, 0.0, THICKNESS, 1.3)
    for b in breaks:
        if np.min(np.abs(z + b)) > 1e-9:
            i = np.argmin(np.abs(z + b))
            z[i] = -b  # move the nearest node onto the face (spacing stays reasonable)
    return np.sort(z)


class _Pardiso:
    """MKL PARDISO through pypardiso: nested-dissection ordering, far less fill than SuperLU."""

    def __init__(self, a):
        import pypardiso

        self.a = sp.csr_matrix(a)
        self.solver = pypardiso.PyPardisoSolver()
        self.solver.factorize(self.a)

    def solve(self, b):
        return self.solver.solve(self.a, b)

    def close(self):
        # PARDISO keeps its factors until told; several meshes in a row would exhaust memory.
        self.solver.free_memory(everything=True)


def _factorise(a):
    try:
        return _Pardiso(a)
    except ImportError:
        # SuperLU fills a 3D stiffness badly; fine for --quick, slow at the default pitch.
        return splu(
            sp.csc_matrix(a),
            permc_spec="MMD_AT_PLUS_A",
            diag_pivot_thresh=0.0,
            options={"SymmetricMode": True},
        )


class LayerFEM:
    """Linear elastic layer on a rigid base with an optional slab inclusion under x > 0."""

    def __init__(self, step: float, case: Case | None):
        from skfem import Basis, BilinearForm, ElementHex1, ElementVector, MeshHex
        from skfem.helpers import ddot, div, sym_grad

        t0 = time.perf_counter()
        self.step = step
        x = graded(-9e-3, 9e-3, step, -HALF_WIDTH, HALF_WIDTH, 1.25)
        y = graded(0.0, 2.5e-3, step, 0.0, HALF_WIDTH, 1.25)
        breaks = [] if case is None else [case.depth, case.depth + SLAB_HEIGHT]
        z = z_nodes(step, 6e-3, breaks)
        mesh = MeshHex.init_tensor(x, y, z)
        e = ElementVector(ElementHex1())
        full = Basis(mesh, e, intorder=2)
        red = Basis(mesh, e, quadrature=(np.full((3, 1), 0.5), np.array([1.0])))

        def modulus(xq):
            if case is None:
                return np.full(xq[0].shape, E_TISSUE)
            zt = -case.depth
            inside = (xq[0] > 0) & (xq[2] < zt) & (xq[2] > zt - SLAB_HEIGHT)
            return np.where(inside, case.modulus, E_TISSUE)

        @BilinearForm
        def shear(u, v, w):
            mu = modulus(w.x) / (2 * (1 + NU))
            return 2 * mu * ddot(sym_grad(u), sym_grad(v))

        @BilinearForm
        def volumetric(u, v, w):
            lam = modulus(w.x) * NU / ((1 + NU) * (1 - 2 * NU))
            return lam * div(u) * div(v)

        k = (shear.assemble(full) + volumetric.assemble(red)).tocsr()
        dofs = full.nodal_dofs  # (3, n_nodes)
        p = mesh.p
        fixed = np.zeros(k.shape[0], dtype=bool)
        base = np.isclose(p[2], -THICKNESS)
        fixed[dofs[:, base].ravel()] = True
        fixed[dofs[1, np.isclose(p[1], 0.0)]] = True  # symmetry plane y = 0
        self.free = np.nonzero(~fixed)[0]
        self.index = -np.ones(k.shape[0], dtype=np.int64)
        self.index[self.free] = np.arange(len(self.free))
        kf = k[self.free][:, self.free]
        self.lu = _factorise(kf)
        top = np.nonzero(np.isclose(p[2], 0.0))[0]
        self.top_xy = p[:2, top].T
        self.top_uz = dofs[2, top]
        self.ndof = k.shape[0]
        self.info = (
            f"{mesh.t.shape[1]} hexes, {len(self.free)} free dofs, "
            f"factorised in {time.perf_counter() - t0:.1f} s"
        )
        self._cache: dict[int, np.ndarray] = {}

    def close(self) -> None:
        if hasattr(self.lu, "close"):
            self.lu.close()

    def compliance(self, nodes: np.ndarray) -> np.ndarray:
        """C[i, j]: downward displacement of node i under a unit downward force at node j."""
        missing = [n for n in nodes if n not in self._cache]
        if missing:
            rhs = np.zeros((len(self.free), len(missing)))
            for c, n in enumerate(missing):
                rhs[self.index[self.top_uz[n]], c] = -1.0
            sol = self.lu.solve(rhs)
            rows = self.index[self.top_uz]
            for c, n in enumerate(missing):
                self._cache[n] = -sol[rows, c]
        return np.stack([self._cache[n] for n in nodes], axis=1)[nodes]

    def indent(self, x0: float, delta: float) -> float:
        """Total force (N, full model) of the ball at (x0, 0) indenting by `delta`."""
        a = math.sqrt(RADIUS * delta)
        dx = self.top_xy[:, 0] - x0
        r = np.hypot(dx, self.top_xy[:, 1])
        cand = np.nonzero(r < min(1.8 * a, 0.98 * RADIUS))[0]
        c = self.compliance(cand)
        c = 0.5 * (c + c.T)
        w = delta - (RADIUS - np.sqrt(RADIUS**2 - r[cand] ** 2))
        # min 1/2 f'Cf - w'f, f >= 0  <=>  NNLS on the Cholesky factor.
        lc = np.linalg.cholesky(c)
        f, _ = nnls(lc.T, np.linalg.solve(lc, w), maxiter=50 * len(cand))
        return 2.0 * float(f.sum())  # the half model carries half the load


def phantom_for(case: Case):
    return load_phantom(
        {
            "name": f"edge-{case.label}",
            "surface": {"kind": "plane", "size": [0.08, 0.08], "thickness": THICKNESS},
            "material": {"youngs_modulus": E_TISSUE, "poisson_ratio": NU},
            "tumours": [
                {
                    "shape": "extruded_polygon",
                    "polygon": [[0.0, -0.03], [0.03, -0.03], [0.03, 0.03], [0.0, 0.03]],
                    "depth": case.depth,
                    "height": SLAB_HEIGHT,
                    "youngs_modulus": case.modulus,
                }
            ],
        }
    )


def normalise(f: np.ndarray, f_lo: float, f_hi: float) -> np.ndarray:
    return (f - f_lo) / (f_hi - f_lo)


def crossing(x: np.ndarray, n: np.ndarray, level: float) -> float:
    """First x where the (monotone-ish) normalised profile crosses `level`, interpolated."""
    s = np.sign(n[-1] - n[0])
    for i in range(len(x) - 1):
        if (n[i] - level) * s <= 0 < (n[i + 1] - level) * s:
            return float(x[i] + (level - n[i]) * (x[i + 1] - x[i]) / (n[i + 1] - n[i]))
    return float("nan")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("docs/figures/fem_edge_profile.png"))
    ap.add_argument("--step", type=float, default=0.25e-3, help="fine FEM mesh pitch (m)")
    ap.add_argument("--quick", action="store_true", help="one case, coarse mesh (smoke test)")
    ap.add_argument(
        "--fem-cache",
        type=Path,
        default=None,
        help="npz of FEM profiles: read the cases it holds instead of solving, write new ones",
    )
    args = ap.parse_args(argv)
    step = 0.5e-3 if args.quick else args.step
    cases = [
        Case("stiff, depth 1 mm", 1.0e-3, 60e3),
        Case("stiff, depth 2.5 mm", 2.5e-3, 60e3),
        Case("stiff, depth 4 mm", 4.0e-3, 60e3),
        Case("soft, depth 1 mm", 1.0e-3, 15e3),
        Case("stiff, depth 2.5 mm, delta 0.5 mm", 2.5e-3, 60e3, 0.5e-3),
        Case("stiff, depth 2.5 mm, delta 2 mm", 2.5e-3, 60e3, 2.0e-3),
    ]
    if args.quick:
        cases = cases[1:2]
    # Plateau references are the sweep's ends, still inside the FEM's uniform fine mesh (so its
    # discretisation error is the same all along the sweep).
    xs = np.arange(-8e-3, 8e-3 + 1e-9, 0.5e-3)

    cache: dict[str, np.ndarray] = {}
    if args.fem_cache is not None and args.fem_cache.exists():
        cache = dict(np.load(args.fem_cache))

    def remember(key: str, value: np.ndarray) -> None:
        cache[key] = value
        if args.fem_cache is not None:
            np.savez(args.fem_cache, **cache)

    print(
        "homogeneous check (linear FEM vs Sneddon sphere x Dimitriadis, and Hertz x Dimitriadis):"
    )
    from scipy.optimize import brentq

    from rmis.plant.contact import bonded_layer_factor, sneddon_sphere

    hom_depths = (0.5e-3, 1e-3, 2e-3)
    key = f"homogeneous|{step:.3g}"
    if key not in cache:
        hom = LayerFEM(step, None)
        print("  mesh:", hom.info)
        remember(key, np.array([hom.indent(0.0, d) for d in hom_depths]))
        hom.close()
    for d, f_fem in zip(hom_depths, cache[key], strict=True):
        a_s = brentq(
            lambda a, d=d: float(sneddon_sphere(a, RADIUS)[0]) - d, 1e-9, RADIUS * (1 - 1e-12)
        )
        phi = bonded_layer_factor(math.sqrt(RADIUS * d), THICKNESS, NU)
        f_sn = E_TISSUE / (1 - NU**2) * float(sneddon_sphere(a_s, RADIUS)[1]) * phi
        f_hz = hertz_force(d, E_TISSUE, NU, RADIUS) * phi
        print(
            f"  delta {d * 1e3:.1f} mm: FEM {f_fem * 1e3:.2f} mN, Sneddon*Phi {f_sn * 1e3:.2f} mN "
            f"(FEM/that {f_fem / f_sn:.3f}), Hertz*Phi {f_hz * 1e3:.2f} mN"
        )

    rows = []
    curves = []
    for case in cases:
        key = f"{case.label}|{step:.3g}"
        if key in cache:
            f_fem = cache[key]
            info = "(cached)"
        else:
            fem = LayerFEM(step, case)
            f_fem = np.array([fem.indent(x, case.delta) for x in xs])
            info = fem.info
            fem.close()
            remember(key, f_fem)
        fem_lo, fem_hi = f_fem[0], f_fem[-1]
        model = ContactModel(phantom_for(case), ContactParams(relaxation_enabled=False))
        f_mod = np.array([model.normal_force(case.delta, x, 0.0) for x in xs])
        mod_lo, mod_hi = f_mod[0], f_mod[-1]
        n_fem = normalise(f_fem, fem_lo, fem_hi)
        n_mod = normalise(f_mod, mod_lo, mod_hi)
        rms = float(np.sqrt(np.mean((n_mod - n_fem) ** 2)))
        x50f, x50m = crossing(xs, n_fem, 0.5), crossing(xs, n_mod, 0.5)
        wf = crossing(xs, n_fem, 0.9) - crossing(xs, n_fem, 0.1)
        wm = crossing(xs, n_mod, 0.9) - crossing(xs, n_mod, 0.1)
        rows.append(
            (
                case.label,
                info,
                rms,
                (x50m - x50f) * 1e3,
                x50f * 1e3,
                wf * 1e3,
                wm * 1e3,
                fem_hi / fem_lo,
                mod_hi / mod_lo,
            )
        )
        curves.append((case, n_fem, n_mod, f_fem, f_mod))
        print(f"{case.label}: mesh {info}")
        print(
            f"  RMS(N_model - N_fem) = {rms:.3f}; edge (N=0.5) FEM {x50f * 1e3:+.2f} mm, "
            f"shift {(x50m - x50f) * 1e3:+.2f} mm; 10-90 % width FEM {wf * 1e3:.2f} mm, "
            f"model {wm * 1e3:.2f} mm; contrast F_tum/F_tis FEM {fem_hi / fem_lo:.3f}, "
            f"model {mod_hi / mod_lo:.3f}"
        )

    print(
        "\n| case | RMS of normalised difference | edge shift (mm) | FEM edge (mm) | "
        "10-90 % width FEM / model (mm) | contrast FEM / model |"
    )
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r[0]} | {r[2]:.3f} | {r[3]:+.2f} | {r[4]:+.2f} | {r[5]:.2f} / {r[6]:.2f} | "
            f"{r[7]:.3f} / {r[8]:.3f} |"
        )

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for k, (case, n_fem, n_mod, f_fem, f_mod) in enumerate(curves):
        col = f"C{k}"
        axes[0].plot(xs * 1e3, n_fem, "o", color=col, ms=4, label=f"FEM, {case.label}")
        axes[0].plot(xs * 1e3, n_mod, "-", color=col, label="model")
        axes[1].plot(xs * 1e3, f_fem * 1e3, "o", color=col, ms=4)
        axes[1].plot(xs * 1e3, f_mod * 1e3, "-", color=col)
    axes[0].set_xlabel("probe x (mm); tumour under x > 0")
    axes[0].set_ylabel("normalised force N(x)")
    axes[0].legend(fontsize=7)
    axes[1].set_xlabel("probe x (mm)")
    axes[1].set_ylabel("normal force (mN): FEM (dots, linear) / model (lines)")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=130)
    print(f"\nfigure: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
