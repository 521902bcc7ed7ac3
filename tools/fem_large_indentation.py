#!/usr/bin/env python
"""Finite-strain FEM of the ball probe indenting a hyperelastic layer, to check the contact law.

Axisymmetric (r, z), quadratic triangles (scikit-fem for mesh and shape functions, our own
vectorised assembly and Newton solver), a rigid spherical-tipped cylinder (the 2 mm ball on its
shaft) pressed frictionlessly into a thick layer bonded to a rigid base, contact by a penalty on
the surface nodes' signed distance to the indenter. The material is the decoupled hyperelastic
law W = Psi(I1bar) + kappa/2 (J - 1)^2 with Psi the neo-Hookean or the fitted Yeoh preset; the
same mesh is also solved with linear kinematics and linear elasticity (small-strain reference).

It prints, per depth delta/R, the finite-strain force, the linear-FEM force, their ratio, and the
contact model's `homogeneous_force` on the same layer, and fits the large-deformation correction
psi(x) = F_fem / F_lin = 1 + c1 x + c2 x^2 (x = delta / R) and the depth up to which it converged,
which `rmis.plant.contact.LARGE_DEFORMATION` holds.

Usage: tools/fem_large_indentation.py [--max-depth 3] [--law neo-hookean|ecoflex-0030-50T] [--quick]

The linear solves use MKL PARDISO through pypardiso when it is installed (`pip install -e .[fem]`)
and fall back to SciPy's SuperLU without it.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))

from rmis.plant.contact import homogeneous_force
from rmis.plant.materials import PRESETS, Material

R = 1.0e-3
# Displacement-only P2 with nu = 0.49 goes unstable under the ball at finite strain (near-locking
# of the hoop/volumetric terms at the axis); nu = 0.45 converges, and the quantity taken from this
# FEM is a ratio to the linear solution on the same mesh and nu, which depends little on nu.
NU = 0.45


def _solver(a):
    try:
        import pypardiso

        return lambda b: pypardiso.spsolve(sp.csr_matrix(a), b)
    except ImportError:
        from scipy.sparse.linalg import splu

        lu = splu(sp.csc_matrix(a))
        return lu.solve


def graded(step: float, fine: float, total: float, growth: float = 1.15) -> np.ndarray:
    x = list(np.arange(0.0, fine + 1e-12, step))
    h = step
    while x[-1] < total - 1e-12:
        h *= growth
        x.append(min(x[-1] + h, total))
    return np.array(x)


class Model:
    def __init__(self, material: Material, step: float, size: float, thickness: float):
        from skfem import Basis, ElementTriP2, ElementVector, MeshTri

        rr = graded(step, 3.0 * R, size)
        zz = -graded(step, 4.0 * R, thickness)[::-1]
        mesh = MeshTri.init_tensor(rr, zz)
        self.mesh = mesh
        self.basis = Basis(mesh, ElementVector(ElementTriP2()), intorder=4)
        b = self.basis
        self.n = b.N
        e_mod = material.youngs_modulus
        self.mu0 = e_mod / (2.0 * (1.0 + NU))
        self.kappa = e_mod / (3.0 * (1.0 - 2.0 * NU))
        self.lam = e_mod * NU / ((1.0 + NU) * (1.0 - 2.0 * NU))
        # Psi'(I1bar) of the law, from its params (neo-Hookean C10 = mu/2; Yeoh: C10, C20, C30).
        if material.law == "neo-hookean":
            c = (self.mu0 / 2.0, 0.0, 0.0)
        elif material.law == "yeoh":
            c = material.params
        else:
            raise ValueError("law: this FEM knows neo-hookean and yeoh")
        self.c = c
        # B operators: for each local dof, its contribution to (F11, F12, F21, F22, F33) at qps.
        nloc = len(b.basis)
        ne, nq = b.dx.shape
        self.r_q = b.mapping.F(b.X)[0]  # (E, Q) radial coordinate of the quadrature points
        self.w_q = b.dx * 2.0 * np.pi * self.r_q
        bm = np.zeros((ne, nq, nloc, 5))
        for i in range(nloc):
            phi = b.basis[i][0]
            g = phi.grad  # (2 comp, 2 deriv, E, Q)
            bm[:, :, i, 0] = g[0, 0]
            bm[:, :, i, 1] = g[0, 1]
            bm[:, :, i, 2] = g[1, 0]
            bm[:, :, i, 3] = g[1, 1]
            bm[:, :, i, 4] = phi.value[0] / self.r_q
        self.bm = bm
        self.edofs = b.element_dofs  # (nloc, E)
        rows = np.repeat(self.edofs[:, None, :], nloc, axis=1)
        cols = np.repeat(self.edofs[None, :, :], nloc, axis=0)
        self.rows, self.cols = rows.ravel(), cols.ravel()
        loc = b.doflocs
        comp = np.zeros(self.n, dtype=np.int64)
        comp[b.nodal_dofs[1]] = 1
        comp[b.facet_dofs[1]] = 1
        self.comp = comp
        fixed = np.isclose(loc[1], -thickness) | ((comp == 0) & np.isclose(loc[0], 0.0))
        self.free = np.nonzero(~fixed)[0]
        # Surface nodes (ur, uz pairs at the same location) with their area weights 2 pi r dl.
        top_f = mesh.facets_satisfying(lambda x: np.isclose(x[1], 0.0))
        wts: dict[int, float] = {}
        pair: dict[int, int] = {}
        for f in top_f:
            v0, v1 = mesh.facets[:, f]
            x0, x1 = mesh.p[0, v0], mesh.p[0, v1]
            length = abs(x1 - x0)
            for v, x in ((v0, x0), (v1, x1)):
                d = b.nodal_dofs[0, v]
                wts[d] = wts.get(d, 0.0) + length / 6.0 * 2.0 * np.pi * x
                pair[d] = b.nodal_dofs[1, v]
            d = b.facet_dofs[0, f]
            wts[d] = wts.get(d, 0.0) + 4.0 * length / 6.0 * 2.0 * np.pi * 0.5 * (x0 + x1)
            pair[d] = b.facet_dofs[1, f]
        self.s_r = np.array(sorted(wts))
        self.s_z = np.array([pair[d] for d in self.s_r])
        self.s_w = np.array([wts[d] for d in self.s_r])
        self.s_r0 = loc[0, self.s_r]
        self.penalty = 1e2 * e_mod / step  # N/m^3: penetration ~ p / penalty ~ step / 100
        self.info = f"{mesh.t.shape[1]} P2 triangles, {len(self.free)} free dofs"

    # ---------------------------------------------------------------- material at quad points
    def _stress_tangent(self, fv: np.ndarray, linear: bool):
        """P (E,Q,5) and dP/dF (E,Q,5,5) for F given as (F11, F12, F21, F22, F33)."""
        if linear:
            # Small strain: sigma = 2 mu eps + lam tr(eps) I on the displacement gradient.
            h = fv.copy()
            h[..., 0] -= 1.0
            h[..., 3] -= 1.0
            h[..., 4] -= 1.0
            c = np.zeros((5, 5))
            mu, lam = self.mu0, self.lam
            for i in (0, 3, 4):
                for j in (0, 3, 4):
                    c[i, j] = lam
                c[i, i] += 2 * mu
            c[1, 1] = c[2, 2] = c[1, 2] = c[2, 1] = mu
            return np.einsum("ij,eqj->eqi", c, h), np.broadcast_to(c, (*fv.shape, 5))
        p0 = self._piola(fv)
        eps = 1e-7
        tan = np.empty((*fv.shape, 5))
        for k in range(5):
            f2 = fv.copy()
            f2[..., k] += eps
            tan[..., :, k] = (self._piola(f2) - p0) / eps
        return p0, tan

    def _piola(self, fv: np.ndarray) -> np.ndarray:
        f11, f12, f21, f22, f33 = (fv[..., k] for k in range(5))
        j2 = f11 * f22 - f12 * f21
        j = j2 * f33
        i1 = f11**2 + f12**2 + f21**2 + f22**2 + f33**2
        jm23 = np.abs(j) ** (-2.0 / 3.0)
        i1b = jm23 * i1
        x = i1b - 3.0
        c10, c20, c30 = self.c
        dpsi = c10 + 2.0 * c20 * x + 3.0 * c30 * x * x
        # F^{-T} components for the block-diagonal F.
        it11, it12, it21, it22, it33 = f22 / j2, -f21 / j2, -f12 / j2, f11 / j2, 1.0 / f33
        a = 2.0 * dpsi * jm23
        b = -2.0 / 3.0 * dpsi * i1b + self.kappa * (j - 1.0) * j
        return np.stack(
            [
                a * f11 + b * it11,
                a * f12 + b * it12,
                a * f21 + b * it21,
                a * f22 + b * it22,
                a * f33 + b * it33,
            ],
            axis=-1,
        )

    def energy_ok(self, u: np.ndarray) -> bool:
        fv = self._defgrad(u)
        j = (fv[..., 0] * fv[..., 3] - fv[..., 1] * fv[..., 2]) * fv[..., 4]
        return bool(np.all(j > 0.0))

    def _defgrad(self, u: np.ndarray) -> np.ndarray:
        ue = u[self.edofs]  # (nloc, E)
        fv = np.einsum("eqic,ie->eqc", self.bm, ue, optimize=True)
        fv[..., 0] += 1.0
        fv[..., 3] += 1.0
        fv[..., 4] += 1.0
        return fv

    # ---------------------------------------------------------------- contact
    def _contact(self, u: np.ndarray, delta: float, linear: bool):
        """Penalty residual and tangent on surface nodes, and the indenter force (N)."""
        zc = R - delta
        r = self.s_r0 + (0.0 if linear else u[self.s_r])
        z = u[self.s_z]
        n_s = len(r)
        g = np.zeros(n_s)
        nr = np.zeros(n_s)
        nz = np.zeros(n_s)
        curv = np.zeros(n_s)
        if linear:
            # Small-strain contact: vertical gap to the indenter above the undeformed position.
            under = self.s_r0 < R
            zind = zc - np.sqrt(np.maximum(R * R - self.s_r0**2, 0.0))
            g[under] = (zind - z)[under]
            nz[under] = -1.0
        else:
            cyl = z >= zc
            g[cyl] = r[cyl] - R
            nr[cyl] = 1.0
            sph = ~cyl
            dr, dz = r[sph], z[sph] - zc
            rho = np.sqrt(dr * dr + dz * dz)
            g[sph] = rho - R
            nr[sph], nz[sph] = dr / rho, dz / rho
            curv[sph] = 1.0 / rho
        pen = np.minimum(g, 0.0)
        k = self.penalty * self.s_w
        # Energy 1/2 k pen^2: gradient k pen n, Hessian k (n n' + pen dn/dx) on active nodes.
        res = np.zeros(self.n)
        res[self.s_r] += k * pen * nr
        res[self.s_z] += k * pen * nz
        act = pen < 0.0
        idx_r, idx_z = self.s_r[act], self.s_z[act]
        ka, pa = k[act], pen[act]
        ar, az, ca = nr[act], nz[act], curv[act]
        hrr = ka * (ar * ar + pa * ca * (1 - ar * ar))
        hzz = ka * (az * az + pa * ca * (1 - az * az))
        hrz = ka * (ar * az - pa * ca * ar * az)
        if linear:
            hrr[:] = 0.0
            hrz[:] = 0.0
        rows = np.concatenate([idx_r, idx_z, idx_r, idx_z])
        cols = np.concatenate([idx_r, idx_z, idx_z, idx_r])
        vals = np.concatenate([hrr, hzz, hrz, hrz])
        kc = sp.coo_matrix((vals, (rows, cols)), shape=(self.n, self.n))
        force = float(np.sum(k * pen * nz))  # upward push of the tissue on the indenter
        return res, kc, force

    # ---------------------------------------------------------------- Newton
    def residual_tangent(self, u: np.ndarray, delta: float, linear: bool):
        fv = self._defgrad(u)
        p, a = self._stress_tangent(fv, linear)
        w = self.w_q
        re = np.einsum("eqic,eqc->ie", self.bm, p * w[..., None])
        ab = np.einsum("eqcd,eqjd->eqcj", a * w[..., None, None], self.bm)
        ke = np.einsum("eqic,eqcj->ije", self.bm, ab)
        res = np.zeros(self.n)
        np.add.at(res, self.edofs, re)
        k = sp.coo_matrix((ke.ravel(), (self.rows, self.cols)), shape=(self.n, self.n))
        rc, kc, force = self._contact(u, delta, linear)
        return res + rc, (k + kc).tocsr(), force

    def solve(self, depths: np.ndarray, linear: bool, verbose: bool = False) -> np.ndarray:
        """Forces at increasing `depths` (nan past the deepest converged one).

        Each depth starts from an extrapolation of the last two solutions (the first from the
        small-strain solution), then Newton with backtracking that keeps every element's J
        positive; a depth that fails is approached in halved increments, four levels deep.
        """
        u = np.zeros(self.n)
        prev: tuple[float, np.ndarray] | None = None
        last = 0.0
        forces = np.full(len(depths), np.nan)
        for i, d in enumerate(depths):
            try:
                u, prev = self._advance(u, prev, last, d, linear, verbose, 4)
            except RuntimeError as exc:
                print(f"  stopped: {exc}")
                break
            last = d
            forces[i] = self.residual_tangent(u, d, linear)[2]
        return forces

    def _advance(self, u, prev, last, d, linear, verbose, levels):
        guess = u
        if prev is not None:
            d0, u0 = prev
            guess = u + (u - u0) * (d - last) / (last - d0)
            if not linear and not self.energy_ok(guess):
                guess = u
        elif not linear:
            guess = self._newton(np.zeros(self.n), d, True, False)
        try:
            return self._newton(guess, d, linear, verbose), (last, u)
        except RuntimeError:
            if levels == 0:
                raise
            mid = 0.5 * (last + d)
            u_mid, prev_mid = self._advance(u, prev, last, mid, linear, verbose, levels - 1)
            return self._advance(u_mid, prev_mid, mid, d, linear, verbose, levels - 1)

    def _newton(self, u: np.ndarray, d: float, linear: bool, verbose: bool) -> np.ndarray:
        fr = self.free
        u = u.copy()
        ref = None
        for it in range(60):
            res, k, _ = self.residual_tangent(u, d, linear)
            rn = float(np.linalg.norm(res[fr]))
            ref = rn if ref is None else ref
            du = np.zeros(self.n)
            du[fr] = -_solver(k[fr][:, fr])(res[fr])
            step = 1.0
            while not linear and not self.energy_ok(u + step * du) and step > 1e-4:
                step *= 0.5
            u += step * du
            if verbose:
                print(f"    d/R {d / R:.3f} it {it} |res| {rn:.3e} step {step:.4f}")
            if np.max(np.abs(step * du)) < 1e-6 * R and step == 1.0:
                return u
        raise RuntimeError(f"Newton did not converge at delta/R = {d / R:.3f}")


def main(argv: list[str] | None = None) -> int:
    global NU
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--max-depth", type=float, default=3.0, help="largest delta / R")
    ap.add_argument("--law", default="neo-hookean", help="neo-hookean or a preset name")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--verbose", action="store_true")
    ap.add_argument("--nu", type=float, default=NU, help="Poisson ratio of the FEM material")
    args = ap.parse_args(argv)
    NU = args.nu
    if args.law == "neo-hookean":
        material = Material(youngs_modulus=30e3, poisson_ratio=NU)
    else:
        material = dataclasses.replace(PRESETS[args.law], poisson_ratio=NU)
    step = 0.1 * R if args.quick else 0.05 * R
    size = thickness = 30.0 * R
    fem = Model(material, step, size, thickness)
    print(f"{material.law} E={material.youngs_modulus:.0f} Pa; mesh {fem.info}")
    depths = np.linspace(0.0, args.max_depth * R, round(args.max_depth * 20) + 1)[1:]
    t0 = time.perf_counter()
    f_lin = fem.solve(depths, linear=True)
    f_nl = fem.solve(depths, linear=False, verbose=args.verbose)
    print(f"solved in {time.perf_counter() - t0:.0f} s")
    law_model = homogeneous_force(depths, material, R, thickness)
    print("delta/R  F_fem (mN)  F_lin (mN)  ratio  model (mN)  model/F_fem")
    for d, a, b, m in zip(depths, f_nl, f_lin, law_model, strict=True):
        if abs(d / R * 4 - round(d / R * 4)) < 1e-9:
            print(
                f"{d / R:6.2f}  {a * 1e3:9.3f}  {b * 1e3:9.3f}  {a / b:6.3f}  {m * 1e3:9.3f}  "
                f"{m / a:6.3f}"
            )
    ok = np.isfinite(f_nl)
    x = depths[ok] / R
    ratio = f_nl[ok] / f_lin[ok]
    # psi(x) = 1 + c1 x + c2 x^2, least squares through psi(0) = 1.
    c1, c2 = np.linalg.lstsq(np.column_stack([x, x * x]), ratio - 1.0, rcond=None)[0]
    misfit = np.max(np.abs(1.0 + c1 * x + c2 * x * x - ratio))
    print(
        f"F_nl / F_lin = 1 + c1 x + c2 x^2 (x = delta/R): c1 = {c1:.4f}, c2 = {c2:.4f}; "
        f"max misfit {misfit:.4f}; converged to x = {x[-1]:.2f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
