"""Convex decomposition of an object for the simulator (MuJoCo collides the convex hull of each mesh geom)."""

from __future__ import annotations

import hashlib
from pathlib import Path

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


#: at most this many pieces are read from a mesh's own decomposition
MAX_BUNDLED_PIECES = 256


def bundled_piece_files(mesh_path: str | Path) -> list[Path]:
    """The convex pieces a mesh file comes with, in the layout of DexGraspBench's and BODex's processed objects
    (``<object>/mesh/<name>.obj`` beside ``<object>/urdf/meshes/convex_piece_*.obj``): that benchmark simulates
    those pieces, so a judge meant to agree with it does too. Empty for a mesh without them."""
    path = Path(mesh_path)
    if path.parent.name != "mesh":
        return []
    return sorted((path.parent.parent / "urdf" / "meshes").glob("convex_piece_*.obj"))


def pieces_digest(files: list[Path]) -> str:
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def read_pieces(files: list[Path], scale: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Convex pieces (vertices × ``scale``, faces) read from mesh files, each checked (finite, a volume)."""
    from evograsp.objects.mesh import read_mesh

    if len(files) > MAX_BUNDLED_PIECES:
        raise InputError(f"{files[0].parent}: {len(files)} convex pieces, more than {MAX_BUNDLED_PIECES}")
    out = []
    for f in files:
        m = read_mesh(f)
        v, fc = np.asarray(m.vertices, dtype=np.float64) * scale, np.asarray(m.faces, dtype=np.int64)
        if len(v) < 4 or len(fc) < 4 or not np.isfinite(v).all() or fc.min() < 0 or fc.max() >= len(v):
            raise InputError(f"{f}: not a convex piece (needs ≥ 4 finite vertices and faces that index them)")
        out.append((v, fc))
    return out
