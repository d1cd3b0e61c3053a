"""Dot products, norms, cross products and rotations of 3-vectors in a fixed order of operations.

Why not ``a @ b``, ``np.dot`` or ``np.linalg.norm``: on float64 they call BLAS (OpenBLAS in numpy's wheels),
whose kernel is picked per CPU at load time (``OPENBLAS_CORETYPE``); kernels sum in different orders and fuse
multiply–adds differently, so the last bits of a result would depend on the machine. Every function here is a
sum written in one order, ``a0·b0 + a1·b1 + a2·b2``, of exact-rounded IEEE-754 operations: the same bits on any
machine (docs/architecture.md, "Portable numbers"). The array forms are numpy element-wise operations in the
same order, which never call BLAS.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray


def dot3(a: Sequence[float], b: Sequence[float]) -> float:
    """a · b of two 3-vectors (any units), summed as a0·b0 + a1·b1 + a2·b2."""
    return float(a[0]) * float(b[0]) + float(a[1]) * float(b[1]) + float(a[2]) * float(b[2])


def norm3(a: Sequence[float]) -> float:
    """|a| of a 3-vector: √(a0² + a1² + a2²)."""
    x, y, z = float(a[0]), float(a[1]), float(a[2])
    return math.sqrt(x * x + y * y + z * z)


def cross3(a: Sequence[float], b: Sequence[float]) -> NDArray[np.float64]:
    """a × b of two 3-vectors, shape (3,)."""
    ax, ay, az = float(a[0]), float(a[1]), float(a[2])
    bx, by, bz = float(b[0]), float(b[1]), float(b[2])
    return np.array((ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx))


def dots(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Row-wise a · b of arrays of 3-vectors, shape ``(..., 3) -> (...)``."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def norms(a: ArrayLike) -> NDArray[np.float64]:
    """Row-wise |a| of an array of 3-vectors, shape ``(..., 3) -> (...)``."""
    return np.sqrt(dots(a, a))


def crosses(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Row-wise a × b of arrays of 3-vectors, shape ``(..., 3)``."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.stack((a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]), axis=-1)


def rotate(matrix: ArrayLike, vectors: ArrayLike) -> NDArray[np.float64]:
    """M·v for a 3×3 matrix and an array of 3-vectors, shape ``(..., 3)``: row i is Σ_j M_ij v_j, j = 0, 1, 2."""
    m = np.asarray(matrix, dtype=float)
    v = np.asarray(vectors, dtype=float)
    return np.stack([m[i, 0] * v[..., 0] + m[i, 1] * v[..., 1] + m[i, 2] * v[..., 2] for i in range(3)], axis=-1)
