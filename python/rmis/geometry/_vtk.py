"""Legacy VTK POLYDATA, which meshio does not read (its legacy reader takes UNSTRUCTURED_GRID and
the structured kinds only) and does not write (it writes UNSTRUCTURED_GRID, which
``vtkPolyDataReader`` and tools built on it, such as SciKit-Surgery, refuse).

Reads ascii and binary files, ``POLYGONS`` and ``TRIANGLE_STRIPS`` in both the classic cell
layout and the 5.x ``OFFSETS``/``CONNECTIVITY`` layout, skipping ``METADATA`` and ``FIELD``
blocks; writes POLYDATA with ``POLYGONS``, binary or ascii.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rmis.geometry._errors import fail
from rmis.geometry._polygons import fan_from_flat

__all__ = ["read_polydata", "write_polydata"]


def strip_triangles(counts: np.ndarray, flat: np.ndarray) -> np.ndarray:
    """Triangles of triangle strips (``counts`` points each, indices concatenated in ``flat``).

    Triangle k of a strip is points (k, k+1, k+2), every other one re-wound so that all face the
    same way. Strips repeat a point to turn a corner or to join two strips; the triangles that
    repeat an index have no area and are dropped.
    """
    counts = np.asarray(counts, dtype=np.int64)
    flat = np.asarray(flat, dtype=np.int64)
    n_tri = np.maximum(counts - 2, 0)
    starts = np.cumsum(counts) - counts
    k = np.arange(n_tri.sum()) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)
    s = np.repeat(starts, n_tri) + k
    odd = k % 2 == 1
    a = np.where(odd, flat[s + 1], flat[s])
    b = np.where(odd, flat[s], flat[s + 1])
    tri = np.stack([a, b, flat[s + 2]], axis=1)
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    return tri[keep]


_TYPES = {
    "bit": None,
    "unsigned_char": "u1",
    "char": "i1",
    "unsigned_short": "u2",
    "short": "i2",
    "unsigned_int": "u4",
    "int": "i4",
    "unsigned_long": "u8",
    "long": "i8",
    "float": "f4",
    "double": "f8",
    "vtktypeint64": "i8",
    "vtktypeint32": "i4",
    "vtkidtype": "i8",
}


class _Cursor:
    """Reads lines and arrays from a legacy VTK file, ascii or binary (always big-endian)."""

    def __init__(self, path: Path, data: bytes, binary: bool, pos: int) -> None:
        self.path, self.data, self.binary, self.pos = path, data, binary, pos

    def line(self) -> str | None:
        """Next non-empty text line, or None at the end."""
        while self.pos < len(self.data):
            nl = self.data.find(b"\n", self.pos)
            nl = len(self.data) if nl < 0 else nl
            s = self.data[self.pos : nl].decode("ascii", errors="replace").strip()
            self.pos = nl + 1
            if s:
                return s
        return None

    def skip_block(self) -> None:
        """Skip a METADATA block, which ends at the first empty line."""
        while self.pos < len(self.data):
            nl = self.data.find(b"\n", self.pos)
            nl = len(self.data) if nl < 0 else nl
            s = self.data[self.pos : nl].strip()
            self.pos = nl + 1
            if not s:
                return

    def array(self, count: int, vtype: str) -> np.ndarray:
        t = _TYPES.get(vtype.lower())
        if t is None:
            raise fail(self.path, f"unsupported VTK data type {vtype!r}")
        if self.binary:
            nbytes = np.dtype(t).itemsize * count
            if self.pos + nbytes > len(self.data):
                raise fail(self.path, "VTK binary array runs past the end of the file")
            # Legacy VTK binary data is always big-endian.
            a = np.frombuffer(self.data, dtype=">" + t, count=count, offset=self.pos)
            self.pos += nbytes
            return a.astype(np.float64 if t[0] == "f" else np.int64)
        rest = self.data[self.pos :].split(None, count)
        if len(rest) < count:
            raise fail(self.path, f"VTK ascii array expects {count} values, file ends early")
        try:
            a = np.array(rest[:count], dtype=np.float64)
        except ValueError:
            raise fail(self.path, "VTK ascii array has non-numeric values") from None
        # The remainder starts right after the last token consumed.
        self.pos = len(self.data) - (len(rest[count]) if len(rest) > count else 0)
        return a if t[0] == "f" else a.astype(np.int64)


def _classic_cells(
    raw: np.ndarray, n_cells: int, path: Path, kw: str
) -> tuple[np.ndarray, np.ndarray]:
    """Split the classic cell list (each cell: point count, then indices) into counts and flat
    indices; triangle-only lists, the common case, take one reshape."""
    if len(raw) == 4 * n_cells and np.all(raw[::4] == 3):
        return np.full(n_cells, 3), raw.reshape(-1, 4)[:, 1:].ravel()
    counts = np.empty(n_cells, dtype=np.int64)
    starts = np.empty(n_cells, dtype=np.int64)
    i = 0
    for c in range(n_cells):
        if i >= len(raw):
            raise fail(path, f"{kw}: cell list shorter than declared")
        counts[c] = raw[i]
        starts[c] = i + 1
        i += 1 + int(raw[i])
    if i != len(raw):
        raise fail(path, f"{kw}: cell sizes do not add up to {len(raw)}")
    mask = np.ones(len(raw), dtype=bool)
    mask[starts - 1] = False
    return counts, raw[mask]


def read_polydata(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Points ``(N, 3)`` and triangles ``(F, 3)`` of a legacy VTK POLYDATA file."""
    data = path.read_bytes()
    lines = data.split(b"\n", 4)
    if len(lines) < 5 or not lines[0].startswith(b"# vtk DataFile"):
        raise fail(path, "not a legacy VTK file (missing '# vtk DataFile' header)")
    mode = lines[2].strip().upper()
    if mode not in (b"ASCII", b"BINARY"):
        raise fail(path, f"VTK third line must be ASCII or BINARY, got {lines[2][:20]!r}")
    ds = lines[3].split()
    if len(ds) < 2 or ds[0].upper() != b"DATASET" or ds[1].upper() != b"POLYDATA":
        raise fail(path, f"only DATASET POLYDATA is supported, got {lines[3][:40]!r}")
    pos = sum(len(x) + 1 for x in lines[:4])
    cur = _Cursor(path, data, mode == b"BINARY", pos)
    points = None
    faces = []
    while True:
        ln = cur.line()
        if ln is None:
            break
        tok = ln.split()
        kw = tok[0].upper()
        try:
            if kw == "POINTS":
                n = int(tok[1])
                points = cur.array(3 * n, tok[2]).reshape(n, 3)
            elif kw == "METADATA":
                cur.skip_block()
            elif kw == "FIELD":
                # A FIELD block of arrays; each array header is "name ncomp ntuples type".
                for _ in range(int(tok[2])):
                    h = (cur.line() or "").split()
                    cur.array(int(h[1]) * int(h[2]), h[3])
            elif kw in ("VERTICES", "LINES", "POLYGONS", "TRIANGLE_STRIPS"):
                n_cells, size = int(tok[1]), int(tok[2])
                nxt_pos = cur.pos
                nxt = cur.line()
                if nxt is not None and nxt.upper().startswith("OFFSETS"):
                    offsets = cur.array(n_cells, nxt.split()[1])
                    conn_hdr = cur.line()
                    if conn_hdr is None or not conn_hdr.upper().startswith("CONNECTIVITY"):
                        raise fail(path, f"{kw}: OFFSETS not followed by CONNECTIVITY")
                    conn = cur.array(size, conn_hdr.split()[1])
                    counts = np.diff(offsets)
                    flat = conn
                else:
                    cur.pos = nxt_pos
                    raw = cur.array(size, "int")
                    counts, flat = _classic_cells(raw, n_cells, path, kw)
                if kw == "POLYGONS":
                    if np.any(np.asarray(counts) < 3):
                        raise fail(path, "POLYGONS: a polygon with fewer than 3 points")
                    faces.append(fan_from_flat(path, counts, flat, "POLYGONS polygon"))
                elif kw == "TRIANGLE_STRIPS":
                    faces.append(strip_triangles(counts, flat))
            elif kw in ("POINT_DATA", "CELL_DATA"):
                break  # attributes follow; the geometry is complete
            else:
                raise fail(path, f"unexpected VTK keyword {tok[0]!r}")
        except (IndexError, ValueError) as e:
            if isinstance(e, ValueError) and str(e).startswith(str(path)):
                raise
            raise fail(path, f"malformed VTK section {ln!r}") from None
    if points is None:
        raise fail(path, "VTK file has no POINTS")
    f = np.concatenate(faces).astype(np.int64) if faces else np.zeros((0, 3), dtype=np.int64)
    return points, f


def write_polydata(path: Path, vertices: np.ndarray, faces: np.ndarray, binary: bool) -> None:
    """A legacy VTK 3.0 POLYDATA file of triangles, float64 points."""
    cells = np.hstack([np.full((len(faces), 1), 3, dtype=np.int64), faces])
    mode = "BINARY" if binary else "ASCII"
    head = f"# vtk DataFile Version 3.0\nrmis\n{mode}\nDATASET POLYDATA\n"
    head += f"POINTS {len(vertices)} double\n"
    with open(path, "wb") as fh:
        fh.write(head.encode())
        if binary:
            fh.write(np.ascontiguousarray(vertices, dtype=">f8").tobytes())
            fh.write(f"\nPOLYGONS {len(faces)} {cells.size}\n".encode())
            fh.write(np.ascontiguousarray(cells, dtype=">i4").tobytes())
            fh.write(b"\n")
        else:
            fh.writelines(f"{x!r} {y!r} {z!r}\n".encode() for x, y, z in vertices.tolist())
            fh.write(f"POLYGONS {len(faces)} {cells.size}\n".encode())
            fh.writelines((" ".join(map(str, row)) + "\n").encode() for row in cells.tolist())
