"""Point clouds and indexed triangle meshes: the types, their measures, components and merging.

Both types are frozen and hold read-only, C-contiguous float64 (and int64 face) arrays, so a mesh
handed from one stage to the next cannot change under it.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components as _graph_components

from rmis._validate import finite_array, integer

__all__ = [
    "PointCloud",
    "TriangleMesh",
    "connected_components",
    "merge_meshes",
    "split_components",
]


def _as_points(a: Any, name: str) -> np.ndarray:
    arr = np.ascontiguousarray(finite_array(a, name, (None, 3)))
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class PointCloud:
    """Points ``(N, 3)`` in metres, optionally with unit normals ``(N, 3)``."""

    points: np.ndarray
    normals: np.ndarray | None = None

    def __post_init__(self) -> None:
        pts = _as_points(self.points, "points")
        object.__setattr__(self, "points", pts)
        if self.normals is not None:
            nrm = _as_points(self.normals, "normals")
            if nrm.shape != pts.shape:
                raise ValueError(
                    f"normals: expected shape {pts.shape} to match points, got {nrm.shape}"
                )
            object.__setattr__(self, "normals", nrm)

    def __len__(self) -> int:
        return len(self.points)


@dataclass(frozen=True, eq=False)
class TriangleMesh:
    """An indexed triangle mesh: ``vertices`` ``(V, 3)`` float64 and ``faces`` ``(F, 3)`` int64.

    Arrays are stored read-only and C-contiguous; faces must index existing vertices.
    """

    vertices: np.ndarray
    faces: np.ndarray

    def __post_init__(self) -> None:
        v = _as_points(self.vertices, "vertices")
        f_in = np.asarray(self.faces)
        if f_in.size == 0:
            f_in = f_in.reshape(0, 3)
        if f_in.ndim != 2 or f_in.shape[1] != 3:
            raise ValueError(f"faces: expected shape (F, 3), got {f_in.shape}")
        if f_in.dtype.kind not in "iu":
            if (
                f_in.dtype.kind == "f"
                and np.all(np.isfinite(f_in))
                and np.all(f_in == np.round(f_in))
            ):
                pass
            else:
                raise ValueError(f"faces: expected integer indices, got dtype {f_in.dtype}")
        f = np.ascontiguousarray(f_in, dtype=np.int64)
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            raise ValueError(
                f"faces: indices must lie in [0, {len(v) - 1}], got range [{f.min()}, {f.max()}]"
            )
        f.setflags(write=False)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    def triangles(self) -> np.ndarray:
        """``(F, 3, 3)`` corner coordinates."""
        return self.vertices[self.faces]

    def _cross(self) -> np.ndarray:
        t = self.triangles()
        return np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])

    def face_areas(self) -> np.ndarray:
        """``(F,)`` triangle areas."""
        return 0.5 * np.linalg.norm(self._cross(), axis=1)

    def area(self) -> float:
        """Total surface area."""
        return float(self.face_areas().sum())

    def face_normals(self) -> np.ndarray:
        """Unit normals by the right-hand rule; zero rows for degenerate faces."""
        c = self._cross()
        n = np.linalg.norm(c, axis=1, keepdims=True)
        return np.divide(c, n, out=np.zeros_like(c), where=n > 0)

    def vertex_normals(self) -> np.ndarray:
        """Area-weighted unit vertex normals; zero rows for unreferenced vertices."""
        c = self._cross()  # length = 2 * area, so summing weights by area
        acc = np.zeros_like(self.vertices)
        for k in range(3):
            np.add.at(acc, self.faces[:, k], c)
        n = np.linalg.norm(acc, axis=1, keepdims=True)
        return np.divide(acc, n, out=np.zeros_like(acc), where=n > 0)

    def volume(self) -> float:
        """Signed enclosed volume (divergence theorem); > 0 for a closed mesh facing outwards."""
        t = self.triangles()
        return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6.0)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo (3,), hi (3,))`` of the vertices."""
        if self.n_vertices == 0:
            raise ValueError("mesh: has no vertices, so no bounds")
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    def transformed(self, matrix: Any) -> TriangleMesh:
        """Apply a 4×4 homogeneous transform; a mirroring transform flips face winding back."""
        m = np.asarray(matrix, dtype=np.float64)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise ValueError(f"matrix: expected a finite 4x4 array, got shape {m.shape}")
        v = self.vertices @ m[:3, :3].T + m[:3, 3]
        faces = self.faces
        if np.linalg.det(m[:3, :3]) < 0:
            # A reflection turns outward normals inward; swapping two corners restores them.
            faces = faces[:, [0, 2, 1]]
        return TriangleMesh(v, faces)

    def scaled(self, factor: float) -> TriangleMesh:
        return TriangleMesh(self.vertices * float(factor), self.faces)

    def translated(self, offset: Any) -> TriangleMesh:
        return TriangleMesh(self.vertices + np.asarray(offset, dtype=np.float64), self.faces)

    def submesh(self, face_mask: Any) -> TriangleMesh:
        """The faces selected by a boolean mask, with unreferenced vertices dropped."""
        faces = self.faces[np.asarray(face_mask, dtype=bool)]
        used, inverse = np.unique(faces.ravel(), return_inverse=True)
        return TriangleMesh(self.vertices[used], inverse.reshape(-1, 3))

    def compacted(self) -> TriangleMesh:
        """Drop degenerate faces (repeated index) and vertices that no face references."""
        f = self.faces
        ok = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
        return self.submesh(ok)

    def edges_unique(self) -> tuple[np.ndarray, np.ndarray]:
        """Undirected edges ``(E, 2)`` and how many faces use each."""
        e = np.sort(self.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        edges, counts = np.unique(e, axis=0, return_counts=True)
        return edges, counts

    def boundary_edge_count(self) -> int:
        """Edges used by an odd number of faces: the rims of holes (0 for a closed surface,
        including one with duplicated faces, whose edges count 4)."""
        if self.n_faces == 0:
            return 0
        return int(np.count_nonzero(self.edges_unique()[1] % 2))

    def is_closed(self) -> bool:
        """Every edge shared by exactly two faces (necessary for a watertight 2-manifold)."""
        if self.n_faces == 0:
            return False
        return bool(np.all(self.edges_unique()[1] == 2))


# --------------------------------------------------------------------------- components


def connected_components(mesh: TriangleMesh) -> tuple[int, np.ndarray]:
    """``(count, labels)``: a component label per vertex, vertices joined by face edges.

    An unreferenced vertex is a component of its own.
    """
    n = mesh.n_vertices
    f = mesh.faces
    rows = np.concatenate([f[:, 0], f[:, 1]])
    cols = np.concatenate([f[:, 1], f[:, 2]])
    g = coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(n, n))
    count, labels = _graph_components(g, directed=False)
    return int(count), labels


def merge_meshes(meshes: Iterable[TriangleMesh]) -> TriangleMesh:
    """One mesh holding all of ``meshes`` (vertices concatenated, faces re-indexed)."""
    parts = list(meshes)
    if not parts:
        raise ValueError("meshes: need at least one mesh to merge")
    offsets = np.cumsum([0] + [m.n_vertices for m in parts[:-1]])
    return TriangleMesh(
        np.concatenate([m.vertices for m in parts]),
        np.concatenate([m.faces + o for m, o in zip(parts, offsets, strict=True)]),
    )


def split_components(mesh: TriangleMesh, min_vertices: int = 1) -> list[TriangleMesh]:
    """Face-connected pieces with at least ``min_vertices`` vertices, largest first.

    Ties in vertex count are broken by the smallest vertex index so that the order is stable.
    """
    integer(min_vertices, "min_vertices", 1)
    count, labels = connected_components(mesh)
    sizes = np.bincount(labels, minlength=count)
    first = np.full(count, mesh.n_vertices, dtype=np.int64)
    np.minimum.at(first, labels, np.arange(mesh.n_vertices))
    order = sorted(range(count), key=lambda c: (-sizes[c], first[c]))
    face_label = labels[mesh.faces[:, 0]] if mesh.n_faces else np.zeros(0, dtype=np.int64)
    out = []
    for c in order:
        if sizes[c] < min_vertices:
            break
        mask = face_label == c
        if mask.any():
            out.append(mesh.submesh(mask))
    return out
