"""A graspable object: validated mesh, fixed-seed point cloud with normals, SDF grid, convex pieces.

Derived data is cached on disk (``$EVOGRASP_CACHE/objects``), keyed by the mesh file's content,
the scale and the parameters, so a mesh renamed or moved is still a cache hit and an edited one a miss.
Cache files are plain ``.npz`` read with ``allow_pickle=False``.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import trimesh

from evograsp.objects.decompose import (
    COACD_PARAMS,
    bundled_piece_files,
    convex_decomposition,
    pieces_digest,
    read_pieces,
)
from evograsp.objects.mesh import MeshInfo, file_digest, load_mesh, validate_mesh
from evograsp.objects.sampling import surface_point_cloud
from evograsp.objects.sdf import DEFAULT_MARGIN, DEFAULT_VOXEL, SDFGrid
from evograsp.paths import atomic_write_bytes, cache_dir

NUM_POINTS = 2048
CACHE_VERSION = 2  # 2: exact SDF magnitudes (see objects/sdf.py)
COLLISION_VERSION = 1  # of collision_sdf's rule (SDFGrid.with_pieces and its band)


@dataclass
class GraspObject:
    """An object in its own frame (metres). ``points``/``normals``: (N, 3) float32 tensors."""

    name: str
    mesh: trimesh.Trimesh
    info: MeshInfo
    points: torch.Tensor
    normals: torch.Tensor
    sdf: SDFGrid
    key: str
    source: str = ""
    scale: float = 1.0
    _parts: list | None = field(default=None, repr=False)
    _collision: SDFGrid | None = field(default=None, repr=False)
    #: the convex piece files the mesh came with (:func:`~evograsp.objects.decompose.bundled_piece_files`)
    piece_files: tuple[Path, ...] = ()

    @property
    def convex_parts(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Convex pieces for the simulator: the mesh's own where it comes with them, else its decomposition;
        read or decomposed once and cached on disk (the key holds the pieces' content)."""
        if self._parts is None:
            path = cache_dir("objects") / f"{self.key}.parts.npz"
            if path.is_file():
                with np.load(path, allow_pickle=False) as z:
                    n = int(z["count"])
                    self._parts = [(z[f"v{i}"], z[f"f{i}"]) for i in range(n)]
            else:
                if self.piece_files:
                    self._parts = read_pieces(list(self.piece_files), self.scale)
                else:
                    self._parts = convex_decomposition(self.mesh)
                arrays = {"count": np.array(len(self._parts))}
                for i, (v, f) in enumerate(self._parts):
                    arrays[f"v{i}"], arrays[f"f{i}"] = v, f
                _save_npz(path, arrays)
        return self._parts

    @property
    def collision_sdf(self) -> SDFGrid:
        """The signed distance to the object as the simulator collides it — the mesh and its convex
        pieces together (:meth:`SDFGrid.with_pieces`) — on the same grid as :attr:`sdf`, built once and
        cached on disk. The projection and the ranking of sampled grasps push the hand out of this: a hand
        clear of the exact mesh can still sit millimetres inside a piece that bridges a concavity, and
        every judge (ours and DexGraspBench's) collides the pieces."""
        if self._collision is None:
            path = cache_dir("objects") / f"{self.key}.collision-{COLLISION_VERSION}.npz"
            if path.is_file():
                with np.load(path, allow_pickle=False) as z:
                    self._collision = SDFGrid(torch.from_numpy(z["sdf"]), self.sdf.lo, self.sdf.hi)
            else:
                self._collision = self.sdf.with_pieces(self.convex_parts)
                _save_npz(path, dict(sdf=self._collision.values.numpy()))
        return self._collision

    def point_cloud(self, with_normals: bool = True) -> torch.Tensor:
        """(N, 6) points and normals (or (N, 3) points), the generator's conditioning input."""
        return torch.cat([self.points, self.normals], -1) if with_normals else self.points


def _save_npz(path: Path, arrays: dict) -> None:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def _cache_key(content: str, scale: float, n_points: int, seed: int, pieces: str | None = None) -> str:
    params = dict(
        v=CACHE_VERSION,
        content=content,
        scale=float(scale),
        n=n_points,
        seed=seed,
        voxel=DEFAULT_VOXEL,
        margin=DEFAULT_MARGIN,
        coacd=COACD_PARAMS,
    )
    if pieces is not None:  # the mesh's own convex pieces (their content), not CoACD's
        params["pieces"] = pieces
    return hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:24]


def _build(name, mesh, info, key, source, scale, n_points, seed, piece_files=()) -> GraspObject:
    path = cache_dir("objects") / f"{key}.npz"
    if path.is_file():
        with np.load(path, allow_pickle=False) as z:
            pts, nrm = z["points"], z["normals"]
            sdf = SDFGrid(torch.from_numpy(z["sdf"]), torch.from_numpy(z["lo"]), torch.from_numpy(z["hi"]))
    else:
        pts, nrm = surface_point_cloud(mesh, n_points, seed)
        sdf = SDFGrid.from_mesh(mesh)
        _save_npz(path, dict(points=pts, normals=nrm, sdf=sdf.values.numpy(), lo=sdf.lo.numpy(), hi=sdf.hi.numpy()))
    return GraspObject(
        name=name,
        mesh=mesh,
        info=info,
        points=torch.as_tensor(pts, dtype=torch.float32),
        normals=torch.as_tensor(nrm, dtype=torch.float32),
        sdf=sdf,
        key=key,
        source=source,
        scale=scale,
        piece_files=tuple(piece_files),
    )


def load_object(
    path: str | Path, scale: float = 1.0, name: str | None = None, n_points: int = NUM_POINTS, seed: int = 0
) -> GraspObject:
    """Load a mesh file (obj, stl, ply, glb, gltf, off) as a :class:`GraspObject`; a mesh that comes with its own
    convex pieces (DexGraspBench's and BODex's object layout) is simulated with those."""
    path = Path(path)
    mesh, info = load_mesh(path, scale)
    pieces = bundled_piece_files(path)
    key = _cache_key(file_digest(path), scale, n_points, seed, pieces_digest(pieces) if pieces else None)
    return _build(name or path.stem, mesh, info, key, str(path), scale, n_points, seed, pieces)


def object_from_mesh(
    mesh: trimesh.Trimesh, name: str, scale: float = 1.0, n_points: int = NUM_POINTS, seed: int = 0
) -> GraspObject:
    """Wrap an in-memory mesh (e.g. a generated primitive) as a :class:`GraspObject`."""
    mesh, info = validate_mesh(mesh, name, scale)
    digest = hashlib.sha256(
        np.ascontiguousarray(mesh.vertices).tobytes() + np.ascontiguousarray(mesh.faces).tobytes()
    ).hexdigest()
    key = _cache_key(digest, 1.0, n_points, seed)
    return _build(name, mesh, info, key, "", scale, n_points, seed)
