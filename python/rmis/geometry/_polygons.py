"""Polygons to triangles, shared by the file readers."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rmis.geometry._errors import fail

__all__ = ["fan_from_flat"]


def fan_from_flat(path: Path, counts: np.ndarray, flat: np.ndarray, what: str) -> np.ndarray:
    """Fan-triangulate polygons stored as ``counts`` and concatenated indices ``flat``, in order.

    Convex n-gons come out exact. A polygon with fewer than 3 vertices is an error of the file
    (``what`` names the record kind in the message).
    """
    counts = np.asarray(counts, dtype=np.int64)
    flat = np.asarray(flat, dtype=np.int64)
    if counts.size == 0:
        return np.zeros((0, 3), dtype=np.int64)
    if counts.min() < 3:
        raise fail(path, f"{what} with fewer than 3 vertices")
    if np.all(counts == 3):
        return flat.reshape(-1, 3)
    starts = np.cumsum(counts) - counts
    n_tri = counts - 2
    poly = np.repeat(np.arange(len(counts)), n_tri)
    k = np.arange(n_tri.sum()) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)
    s = starts[poly]
    return np.stack([flat[s], flat[s + k + 1], flat[s + k + 2]], axis=1)
