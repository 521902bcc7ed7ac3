"""Mesh builders shared by the geometry and plant tests, as factory fixtures.

With ``--import-mode=importlib`` test modules cannot import each other (nor this file), so the
builders are handed out as fixtures: ``def test_x(box_mesh): m = box_mesh(2.0)``.
"""

from __future__ import annotations

import numpy as np
import pytest

from rmis.geometry import TriangleMesh

# The faces of the unit box below as quads (a, b, c, d), counter-clockwise seen from outside.
_BOX_QUADS = ((0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3))


def _box(size=1.0, center=(0.0, 0.0, 0.0)) -> TriangleMesh:
    v = np.array(
        [[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]
    ) * np.asarray(size) + np.asarray(center)
    f = [t for a, b, c, d in _BOX_QUADS for t in ((a, b, c), (a, c, d))]
    return TriangleMesh(v, np.array(f))


def _uv_sphere(
    radius=1.0, center=(0.0, 0.0, 0.0), *, n_lat: int = 24, n_lon: int = 48
) -> TriangleMesh:
    th = np.linspace(0, np.pi, n_lat + 1)[1:-1]
    ph = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
    ring = np.stack(
        [
            np.outer(np.sin(th), np.cos(ph)),
            np.outer(np.sin(th), np.sin(ph)),
            np.outer(np.cos(th), np.ones_like(ph)),
        ],
        axis=-1,
    ).reshape(-1, 3)
    v = np.vstack([[0, 0, 1], ring, [0, 0, -1]]) * radius + np.asarray(center)
    idx = 1 + np.arange(len(th) * n_lon).reshape(len(th), n_lon)
    nxt = np.roll(np.arange(n_lon), -1)
    f = [np.column_stack([np.zeros(n_lon, int), idx[0], idx[0, nxt]])]
    a, b, a2, b2 = idx[:-1], idx[1:], idx[:-1][:, nxt], idx[1:][:, nxt]
    f += [np.stack([a, b, b2], -1).reshape(-1, 3), np.stack([a, b2, a2], -1).reshape(-1, 3)]
    f.append(np.column_stack([np.full(n_lon, len(v) - 1), idx[-1, nxt], idx[-1]]))
    return TriangleMesh(v, np.concatenate(f))


@pytest.fixture(scope="session")
def box_mesh():
    """``box_mesh(size=1.0, center=(0, 0, 0))``: a closed, outward-facing axis-aligned box.

    8 vertices, 12 triangles; ``size`` is the edge length (a cube) or ``(sx, sy, sz)``.
    """
    return _box


@pytest.fixture(scope="session")
def sphere_mesh():
    """``sphere_mesh(radius=1.0, center=(0, 0, 0), *, n_lat=24, n_lon=48)``: a closed UV sphere.

    Two poles plus ``n_lat - 1`` latitude rings of ``n_lon`` vertices, outward winding.
    """
    return _uv_sphere
