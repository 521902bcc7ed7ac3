"""Checks shared by the plant's surfaces and tumours (their messages are part of their API)."""

from __future__ import annotations

import math

import numpy as np


def points3(points) -> np.ndarray:
    """``points`` as an (N, 3) float array (a single point becomes (1, 3)), or a ValueError."""
    a = np.asarray(points, dtype=np.float64)
    if a.ndim == 1 and a.shape[0] == 3:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"points: expected shape (N, 3), got {np.shape(points)}")
    return a


def positive(value, name: str) -> float:
    """``value`` as a float; ``ValueError`` naming ``name`` unless it is finite and > 0."""
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name}: must be > 0, got {value}")
    return v
