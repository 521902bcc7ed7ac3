"""Ray and closest-point queries on triangle meshes: vertical rays and point–triangle distance."""

from __future__ import annotations

from itertools import chain

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from rmis._validate import as_array, finite_array, positive
from rmis.geometry.mesh import TriangleMesh

__all__ = ["ClosestPointFinder", "VerticalRayCaster", "closest_points_on_triangles"]


def closest_points_on_triangles(
    p: ArrayLike, a: ArrayLike, b: ArrayLike, c: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """Closest point to each ``p[i]`` on triangle ``(a[i], b[i], c[i])`` (all ``(N, 3)``).

    Ericson, *Real-Time Collision Detection* §5.1.5, vectorised by evaluating the Voronoi-region
    tests for every row and selecting with masks. Returns ``(points, barycentric (N, 3))``.
    """
    pts = finite_array(p, "p", (None, 3))
    n = len(pts)
    abc = [finite_array(v, name, (n, 3)) for name, v in (("a", a), ("b", b), ("c", c))]
    return _closest_points(pts, *abc)


def _closest_points(
    p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`closest_points_on_triangles` on checked arrays (the finder's inner loop)."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3 = np.einsum("ij,ij->i", ab, bp)
    d4 = np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5 = np.einsum("ij,ij->i", ab, cp)
    d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2

    n = len(p)
    bary = np.empty((n, 3))
    done = np.zeros(n, dtype=bool)

    def assign(mask: np.ndarray, w: np.ndarray) -> None:
        nonlocal done
        m = mask & ~done
        bary[m] = w[m] if w.ndim == 2 else w
        done |= m

    with np.errstate(divide="ignore", invalid="ignore"):
        assign((d1 <= 0) & (d2 <= 0), np.array([1.0, 0.0, 0.0]))
        assign((d3 >= 0) & (d4 <= d3), np.array([0.0, 1.0, 0.0]))
        v = d1 / (d1 - d3)
        assign((vc <= 0) & (d1 >= 0) & (d3 <= 0), np.stack([1 - v, v, 0 * v], axis=1))
        assign((d6 >= 0) & (d5 <= d6), np.array([0.0, 0.0, 1.0]))
        w = d2 / (d2 - d6)
        assign((vb <= 0) & (d2 >= 0) & (d6 <= 0), np.stack([1 - w, 0 * w, w], axis=1))
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        assign((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), np.stack([0 * w, 1 - w, w], axis=1))
        denom = 1.0 / (va + vb + vc)
        v = vb * denom
        w = vc * denom
        assign(np.ones(n, dtype=bool), np.stack([1 - v - w, v, w], axis=1))
    q = bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:3] * c
    return q, bary


# --------------------------------------------------------------------------- vertical rays


class VerticalRayCaster:
    """Intersections of vertical lines ``(x, y, ·)`` with a triangle mesh.

    Triangles are bucketed on a uniform xy grid so that a query touches only the triangles whose
    bounding box covers its cell; this keeps a million queries against a 20k-face mesh in the
    seconds range. Rays through a shared edge would hit both neighbours, so hits closer than
    ``1e-9`` × the mesh extent along one line are merged.
    """

    def __init__(self, mesh: TriangleMesh, cell: float | None = None) -> None:
        if mesh.n_faces == 0:
            raise ValueError("mesh: has no faces to intersect")
        tri = mesh.triangles()
        nz = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2]
        lo, hi = mesh.bounds()
        extent = float(np.max(hi - lo))
        # Vertical faces contain no vertical line in general position; dropping them avoids
        # dividing by their zero projected area.
        keep = np.abs(nz) > 1e-14 * max(extent, 1e-300) ** 2
        self._tri = tri[keep]
        self._up = nz[keep] > 0
        self._tol = 1e-9 * max(extent, 1e-300)
        xy = self._tri[:, :, :2]
        tmin = xy.min(axis=1)
        tmax = xy.max(axis=1)
        if cell is None:
            size = np.median(np.max(tmax - tmin, axis=1)) if len(xy) else extent
            cell = max(float(size) * 1.5, extent * 1e-4, 1e-12)
        self._cell = positive(cell, "cell")
        self._origin = lo[:2] - 1e-9 * extent
        self._shape = (
            int(np.floor((hi[0] - self._origin[0]) / self._cell)) + 1,
            int(np.floor((hi[1] - self._origin[1]) / self._cell)) + 1,
        )
        i0 = np.floor((tmin - self._origin) / self._cell).astype(np.int64)
        i1 = np.floor((tmax - self._origin) / self._cell).astype(np.int64)
        i0 = np.clip(i0, 0, np.array(self._shape) - 1)
        i1 = np.clip(i1, 0, np.array(self._shape) - 1)
        nx = i1[:, 0] - i0[:, 0] + 1
        ny = i1[:, 1] - i0[:, 1] + 1
        counts = nx * ny
        tri_id = np.repeat(np.arange(len(xy)), counts)
        local = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        cx = i0[tri_id, 0] + local % nx[tri_id]
        cy = i0[tri_id, 1] + local // nx[tri_id]
        cell_id = cx * self._shape[1] + cy
        order = np.argsort(cell_id, kind="stable")
        self._cell_tris = tri_id[order]
        n_cells = self._shape[0] * self._shape[1]
        self._start = np.searchsorted(cell_id[order], np.arange(n_cells + 1))
        self._xy_lo = lo[:2]
        self._xy_hi = hi[:2]

    def hits(
        self, xy: np.ndarray, chunk: int = 400_000
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All hits: ``(query index, z, facing up)`` arrays sorted by query index then z."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        q_all, z_all, up_all = [], [], []
        ij = np.floor((xy - self._origin) / self._cell).astype(np.int64)
        inside = (
            (ij[:, 0] >= 0)
            & (ij[:, 0] < self._shape[0])
            & (ij[:, 1] >= 0)
            & (ij[:, 1] < self._shape[1])
        )
        qi = np.nonzero(inside)[0]
        cid = ij[qi, 0] * self._shape[1] + ij[qi, 1]
        counts = self._start[cid + 1] - self._start[cid]
        csum = np.cumsum(counts)
        pos = 0
        while pos < len(qi):
            # Split the queries so that the (query, candidate) pairs of one batch stay bounded.
            base = csum[pos - 1] if pos else 0
            end = int(np.searchsorted(csum, base + chunk, side="right"))
            end = max(end, pos + 1)
            sl = slice(pos, end)
            cnt = counts[sl]
            q = np.repeat(qi[sl], cnt)
            local = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            t = self._cell_tris[np.repeat(self._start[cid[sl]], cnt) + local]
            tri = self._tri[t]
            p = xy[q]
            a = tri[:, 0]
            e1 = tri[:, 1] - a
            e2 = tri[:, 2] - a
            d = p - a[:, :2]
            det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
            u = (d[:, 0] * e2[:, 1] - d[:, 1] * e2[:, 0]) / det
            v = (e1[:, 0] * d[:, 1] - e1[:, 1] * d[:, 0]) / det
            eps = 1e-12
            ok = (u >= -eps) & (v >= -eps) & (u + v <= 1 + eps)
            z = a[ok, 2] + u[ok] * e1[ok, 2] + v[ok] * e2[ok, 2]
            q_all.append(q[ok])
            z_all.append(z)
            up_all.append(self._up[t[ok]])
            pos = end
        if not q_all:
            return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0, dtype=bool)
        q = np.concatenate(q_all)
        z = np.concatenate(z_all)
        up = np.concatenate(up_all)
        order = np.lexsort((z, q))
        q, z, up = q[order], z[order], up[order]
        if len(q) > 1:
            dup = np.zeros(len(q), dtype=bool)
            dup[1:] = (q[1:] == q[:-1]) & (np.abs(z[1:] - z[:-1]) <= self._tol)
            q, z, up = q[~dup], z[~dup], up[~dup]
        return q, z, up

    def top_bottom(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Highest and lowest hit per query; ``nan`` where the line misses the mesh."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        q, z, _ = self.hits(xy)
        top = np.full(len(xy), np.nan)
        bot = np.full(len(xy), np.nan)
        if len(q):
            first = np.ones(len(q), dtype=bool)
            first[1:] = q[1:] != q[:-1]
            last = np.ones(len(q), dtype=bool)
            last[:-1] = q[1:] != q[:-1]
            bot[q[first]] = z[first]
            top[q[last]] = z[last]
        return top, bot

    def inside(self, points: np.ndarray) -> np.ndarray:
        """Even-odd test: a point is inside a closed mesh when an odd number of hits lie above."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        q, z, _ = self.hits(p[:, :2])
        above = z > p[q, 2]
        count = np.bincount(q[above], minlength=len(p))
        return (count % 2) == 1


class ClosestPointFinder:
    """Exact closest points on a triangle mesh for many queries.

    A k-d tree on the face centroids finds the candidates; the exact point–triangle distance
    decides among them. Query cost grows with the distance to the mesh, so it is fast near the
    surface (where a probe is) and slower far from it.
    """

    def __init__(self, mesh: TriangleMesh) -> None:
        if not isinstance(mesh, TriangleMesh):
            raise ValueError(f"mesh: expected a TriangleMesh, got {type(mesh).__name__}")
        if mesh.n_faces == 0:
            raise ValueError("mesh: has no faces to find points on")
        self._tri = mesh.triangles()
        self._centroids = self._tri.mean(axis=1)
        self._radii = np.max(
            np.linalg.norm(self._tri - self._centroids[:, None, :], axis=2), axis=1
        )
        self._reach = float(np.max(self._radii))
        self._tree = cKDTree(self._centroids)

    def query(self, points: ArrayLike, chunk: int = 4096) -> tuple[np.ndarray, np.ndarray]:
        """Closest points ``(N, 3)`` to ``points`` ``(N, 3)`` and the index of the face of each."""
        p = as_array(np.atleast_2d(points), "points", 2, 3)
        q = np.empty_like(p)
        face = np.empty(len(p), dtype=np.int64)
        for s in range(0, len(p), chunk):  # bounded memory for the candidate pairs
            q[s : s + chunk], face[s : s + chunk] = self._query_chunk(p[s : s + chunk])
        return q, face

    def _query_chunk(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tri = self._tri
        # The exact distance to the faces of the k nearest centroids bounds the answer from
        # above; a face can only beat that bound if its centroid lies within bound + its own
        # radius, which is the candidate set searched exactly.
        k = min(8, len(tri))
        _, near = self._tree.query(p, k=k)
        near = near.reshape(len(p), k)
        pk = np.repeat(p, k, axis=0)
        t0 = tri[near.ravel()]
        q0, _ = _closest_points(pk, t0[:, 0], t0[:, 1], t0[:, 2])
        bound = np.linalg.norm(pk - q0, axis=1).reshape(len(p), k).min(axis=1)
        cand = self._tree.query_ball_point(p, bound + self._reach + 1e-12)
        counts = np.fromiter(map(len, cand), dtype=np.int64, count=len(p))
        flat = np.fromiter(chain.from_iterable(cand), dtype=np.int64, count=int(counts.sum()))
        qi = np.repeat(np.arange(len(p)), counts)
        keep = (
            np.linalg.norm(p[qi] - self._centroids[flat], axis=1) - self._radii[flat]
            <= bound[qi] + 1e-12
        )
        qi, flat = qi[keep], flat[keep]
        t = tri[flat]
        qq, _ = _closest_points(p[qi], t[:, 0], t[:, 1], t[:, 2])
        dist = np.linalg.norm(p[qi] - qq, axis=1)
        # Per query, the candidate with the smallest distance.
        order = np.lexsort((dist, qi))
        first = np.ones(len(order), dtype=bool)
        first[1:] = qi[order][1:] != qi[order][:-1]
        best = order[first]
        q = np.empty_like(p)
        face = np.empty(len(p), dtype=np.int64)
        q[qi[best]] = qq[best]
        face[qi[best]] = flat[best]
        return q, face
