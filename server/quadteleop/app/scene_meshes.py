"""Unit primitives for the scene's batched meshes: each URDF box, cylinder and sphere is one
instance of these, scaled per instance (``ShapeGroup.scales``).

Example::

    >>> vertices, faces = UNIT_MESHES["cylinder"]()   # (V, 3) float32, (F, 3) uint32
"""

from __future__ import annotations

import numpy as np


def unit_box() -> tuple[np.ndarray, np.ndarray]:
    """A cube of side 1 centred on the origin: (8, 3) vertices, (12, 3) faces."""
    v = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    f = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
         (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    return v.astype(np.float32), np.array(f, dtype=np.uint32)


def unit_cylinder(n: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Radius 1, height 1 along z, centred: side, top and bottom caps."""
    a = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a)], axis=1)
    v = np.concatenate([np.c_[ring, np.full(n, -0.5)], np.c_[ring, np.full(n, 0.5)],
                        [[0, 0, -0.5], [0, 0, 0.5]]])
    f = []
    for i in range(n):
        j = (i + 1) % n
        f += [(i, j, n + j), (i, n + j, n + i), (2 * n, j, i), (2 * n + 1, n + i, n + j)]
    return v.astype(np.float32), np.array(f, dtype=np.uint32)


def unit_sphere(n_lat: int = 8, n_lon: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Radius 1, centred: a latitude-longitude mesh with poles."""
    v = [[0.0, 0.0, 1.0]]
    for i in range(1, n_lat):
        th = np.pi * i / n_lat
        for j in range(n_lon):
            ph = 2 * np.pi * j / n_lon
            v.append([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
    v.append([0.0, 0.0, -1.0])
    bottom = len(v) - 1
    f = []
    for j in range(n_lon):
        f.append((0, 1 + j, 1 + (j + 1) % n_lon))
    for i in range(n_lat - 2):
        r0, r1 = 1 + i * n_lon, 1 + (i + 1) * n_lon
        for j in range(n_lon):
            jn = (j + 1) % n_lon
            f += [(r0 + j, r1 + j, r1 + jn), (r0 + j, r1 + jn, r0 + jn)]
    last = 1 + (n_lat - 2) * n_lon
    for j in range(n_lon):
        f.append((bottom, last + (j + 1) % n_lon, last + j))
    return np.array(v, dtype=np.float32), np.array(f, dtype=np.uint32)


UNIT_MESHES = {"box": unit_box, "cylinder": unit_cylinder, "sphere": unit_sphere}
