"""Row-wise vector products for meshes of any size.

:func:`numpy.cross` moves the vector axis to the end and promotes and copies both operands
before it multiplies: on (F, 3) rows it is 12–18 times slower than the three products written
out (460 ms against 26 ms for 650k rows), and a 328k-face mesh file took seconds in it while
loading. These give the same results bit for bit (the same products and differences, in the
same order).
"""

from __future__ import annotations

import numpy as np


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b along the last axis (length 3) of two arrays of one shape (..., 3):
    (a₁b₂ − a₂b₁, a₂b₀ − a₀b₂, a₀b₁ − a₁b₀), as :func:`numpy.cross` computes it."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)
