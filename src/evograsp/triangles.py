"""Area-weighted sampling of points on triangles (numpy only), shared by the hand's collision surface
and the objects' point clouds."""

from __future__ import annotations

import numpy as np


def sample_triangles(
    triangles: np.ndarray, weights: np.ndarray, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points uniform on (T, 3, 3) ``triangles``, each drawn on a triangle chosen with probability
    proportional to ``weights`` (T,) (their areas, or any multiple of them).

    Returns the chosen triangles' indices (n,) and the points (n, 3). Draws from ``rng`` in a fixed
    order (triangles, then the two barycentric coordinates), so a seed gives the same points."""
    f = rng.choice(len(triangles), size=n, p=weights / weights.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u, v = np.where(flip, 1 - u, u), np.where(flip, 1 - v, v)
    t = triangles[f]
    return f, t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
