"""PLY through plyfile, which reads every layout (ascii and both binary byte orders, any elements,
property types and list names) and writes ascii and binary; this adapter keeps rmis's part.

* Points are the ``vertex`` element's ``x y z`` as float64, normals its ``nx ny nz`` when all
  three are there. Polygons are the ``face`` element's index list (``vertex_indices``, or
  ``vertex_index`` as some exporters name it, or its only list), fan-triangulated in file order.
  Other elements and properties are read and ignored.
* plyfile memory-maps a binary element with a list only when told the list's length, and reads it
  row by row in Python otherwise (80 ms instead of 0.6 ms for the 18k faces of the kidney). The
  first pass therefore assumes triangles, which plyfile checks on every row; a file with other
  polygons fails that check and is read again, row by row.
* plyfile's exceptions become ``ValueError("<path>: <problem>")``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import plyfile

from rmis.geometry._errors import fail
from rmis.geometry._polygons import fan_from_flat

__all__ = ["PlyContents", "read_ply", "write_ply"]

_FACE_LISTS = ("vertex_indices", "vertex_index")
_AS_TRIANGLES = {"face": dict.fromkeys(_FACE_LISTS, 3)}


@dataclass(frozen=True)
class PlyContents:
    """What rmis takes from a PLY file."""

    points: np.ndarray  # (N, 3) float64
    normals: np.ndarray | None  # (N, 3) float64 when the file has nx, ny, nz
    faces: np.ndarray  # (F, 3) int64, polygons fan-triangulated


def _problem(e: Exception) -> str:
    if isinstance(e, plyfile.PlyHeaderParseError):
        if e.message == "expected 'ply'":
            return "not a PLY file (missing 'ply' magic)"
        if e.message == "early end-of-file":
            return "PLY header has no 'end_header'"
        return f"bad PLY header line {e.line}: {e.message}"
    if isinstance(e, plyfile.PlyElementParseError):
        if e.message == "early end-of-file" and e.element is not None:
            return f"PLY element '{e.element.name}' runs past the end of the file"
        return f"bad PLY data ({e})"
    if isinstance(e, UnicodeDecodeError):  # plyfile decodes the header and ascii bodies strictly
        return "PLY file has non-ASCII text"
    return f"malformed PLY file ({type(e).__name__}: {e})"


def _parse(path: Path) -> plyfile.PlyData:
    try:
        try:
            return plyfile.PlyData.read(path, known_list_len=_AS_TRIANGLES)
        except plyfile.PlyElementParseError as e:
            if e.element is None or e.element.name != "face":
                raise
        return plyfile.PlyData.read(path)
    # plyfile lets some errors of the file through as they come: the UnicodeDecodeError of non-ASCII
    # text, numpy's OverflowError of an ascii value out of its type's range, its ValueError of a
    # negative count.
    except (plyfile.PlyParseError, ValueError, OverflowError) as e:
        raise fail(path, _problem(e)) from None


def _column(path: Path, vertex: plyfile.PlyElement, name: str) -> np.ndarray:
    prop = vertex.ply_property(name)
    if isinstance(prop, plyfile.PlyListProperty):
        raise fail(path, f"PLY vertex property '{name}' is a list, not a number")
    return np.asarray(vertex[name], dtype=np.float64)


def _polygons(path: Path, face: plyfile.PlyElement) -> np.ndarray:
    lists = [p.name for p in face.properties if isinstance(p, plyfile.PlyListProperty)]
    named = [n for n in _FACE_LISTS if n in lists]
    if not named and len(lists) != 1:
        raise fail(path, f"PLY face element needs a list named {' or '.join(_FACE_LISTS)}")
    rows = face[named[0] if named else lists[0]]
    if rows.dtype != object:  # memory-mapped triangles, (F, 3)
        return fan_from_flat(path, np.full(len(rows), rows.shape[1]), rows.ravel(), "PLY face")
    counts = np.array([len(r) for r in rows], dtype=np.int64)
    flat = np.concatenate(rows) if len(rows) else np.zeros(0, dtype=np.int64)
    return fan_from_flat(path, counts, flat, "PLY face")


def read_ply(path: Path) -> PlyContents:
    """Points, normals (when present) and triangles of a PLY file."""
    data = _parse(path)
    if "vertex" not in data:
        raise fail(path, "PLY file has no vertex element")
    vertex = data["vertex"]
    names = {p.name for p in vertex.properties}
    for k in ("x", "y", "z"):
        if k not in names:
            raise fail(path, f"PLY vertex element lacks property '{k}'")
    points = np.stack([_column(path, vertex, k) for k in ("x", "y", "z")], axis=1)
    normals = None
    if names >= {"nx", "ny", "nz"}:
        normals = np.stack([_column(path, vertex, k) for k in ("nx", "ny", "nz")], axis=1)
    faces = _polygons(path, data["face"]) if "face" in data else np.zeros((0, 3), dtype=np.int64)
    return PlyContents(points, normals, faces)


def write_ply(
    path: Path,
    points: np.ndarray,
    faces: np.ndarray | None,
    normals: np.ndarray | None,
    binary: bool,
) -> None:
    """Write float64 points (and normals) and, when given, triangles as 32-bit ``int`` indices,
    which every PLY reader knows; binary files are little-endian."""
    names = ["x", "y", "z"] + (["nx", "ny", "nz"] if normals is not None else [])
    cols = points if normals is None else np.hstack([points, normals])
    vertex = np.empty(len(cols), dtype=[(n, "f8") for n in names])
    for i, n in enumerate(names):
        vertex[n] = cols[:, i]
    elements = [plyfile.PlyElement.describe(vertex, "vertex")]
    if faces is not None:
        face = np.empty(len(faces), dtype=[("vertex_indices", "i4", (3,))])
        face["vertex_indices"] = faces
        elements.append(plyfile.PlyElement.describe(face, "face"))
    ply = plyfile.PlyData(elements, text=not binary, byte_order="<", comments=["rmis"])
    ply.write(path)
