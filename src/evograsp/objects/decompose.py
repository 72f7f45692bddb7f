"""Convex decomposition of an object for the simulator (MuJoCo collides the convex hull of each mesh geom)."""

from __future__ import annotations

import numpy as np
import trimesh

from evograsp.errors import InputError

#: CoACD settings: concavity threshold 0.08 and ≤ 16 pieces balance fidelity (Pen. measured on the
#: exact mesh anyway) against simulation speed; tree search trimmed for a few seconds per object.
COACD_PARAMS = dict(
    threshold=0.08, max_convex_hull=16, mcts_iterations=60, resolution=1000, preprocess_resolution=30, seed=0
)
#: A mesh whose volume is within this fraction of its hull's is used as its own hull.
CONVEX_TOLERANCE = 0.01


def convex_decomposition(mesh: trimesh.Trimesh) -> list[tuple[np.ndarray, np.ndarray]]:
    """Convex pieces (vertices, faces) covering ``mesh``."""
    hull = mesh.convex_hull
    if mesh.is_watertight and mesh.volume > 0 and abs(hull.volume - mesh.volume) <= CONVEX_TOLERANCE * hull.volume:
        return [(np.asarray(hull.vertices), np.asarray(hull.faces))]
    import coacd

    coacd.set_log_level("error")
    try:
        parts = coacd.run_coacd(coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)), **COACD_PARAMS)
    except Exception as e:
        raise InputError(f"convex decomposition failed: {e}") from None
    out = []
    for v, f in parts:
        v, f = np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)
        if len(v) >= 4 and len(f) >= 4:
            out.append((v, f))
    if not out:
        raise InputError("convex decomposition produced no usable piece")
    return out
