"""Fixed-seed surface point clouds with normals (farthest point sampling, pure numpy)."""

from __future__ import annotations

import numpy as np
import trimesh

from evograsp.triangles import sample_triangles


def farthest_point_sampling(points: np.ndarray, k: int, start: int = 0) -> np.ndarray:
    """Indices (k,) of ``k`` points of (N, 3) ``points`` chosen greedily farthest from those chosen."""
    n = len(points)
    if k >= n:
        return np.arange(n)
    idx = np.empty(k, dtype=np.int64)
    idx[0] = start
    dist = np.full(n, np.inf)
    for i in range(1, k):
        d = ((points - points[idx[i - 1]]) ** 2).sum(1)
        np.minimum(dist, d, out=dist)
        idx[i] = int(np.argmax(dist))
    return idx


def surface_point_cloud(
    mesh: trimesh.Trimesh, n: int = 2048, seed: int = 0, oversample: int = 8
) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) points and (n, 3) unit outward normals on the surface: ``oversample × n`` area-uniform
    samples thinned to ``n`` by farthest point sampling. Deterministic for a given seed."""
    rng = np.random.default_rng(seed)
    m = n * oversample
    f, pts = sample_triangles(mesh.triangles, mesh.area_faces, m, rng)
    keep = farthest_point_sampling(pts, n, start=int(rng.integers(m)))
    return pts[keep], np.asarray(mesh.face_normals[f[keep]], dtype=np.float64)
