"""Reading and validating user meshes at the boundary: every failure is one clear line."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from evograsp.errors import InputError

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
#: A grasped object's bounding box must have its largest side within these bounds (metres).
MIN_SIZE, MAX_SIZE = 0.01, 0.60
#: ... and its smallest side at least this (metres): a flat sheet has no inside to grasp or judge.
MIN_THICKNESS = 0.001


@dataclass(frozen=True)
class MeshInfo:
    """What validation found and did."""

    watertight: bool
    repaired: bool
    num_faces: int
    extents: tuple[float, float, float]


def file_digest(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_mesh(path: str | Path) -> trimesh.Trimesh:
    """Read a mesh file as one triangle mesh (scenes are merged), without validating it."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"mesh file not found: {path}")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise InputError(f"unsupported mesh format '{path.suffix}' for {path} (use one of {', '.join(MESH_SUFFIXES)})")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except (ModuleNotFoundError, UnicodeDecodeError):
        # a binary file that is no valid mesh makes trimesh retry it as text (and reach for an optional decoder)
        raise InputError(f"cannot read mesh {path}: not a valid {path.suffix.lower()} file") from None
    except Exception as e:  # trimesh raises many types for broken files
        raise InputError(
            f"cannot read mesh {path}: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
        ) from None
    if not isinstance(mesh, trimesh.Trimesh):
        raise InputError(f"{path} holds no triangle mesh")
    return mesh


def validate_mesh(mesh: trimesh.Trimesh, name: str, scale: float = 1.0) -> tuple[trimesh.Trimesh, MeshInfo]:
    """Scale, check and (where possible) repair a mesh. Raises :class:`InputError` on bad input.

    Checks: non-empty, finite, a largest bounding-box side between 1 cm and 60 cm after ``scale``
    (so a mesh in millimetres is caught and the error names the ``--scale`` to use), some faces of
    non-zero area, and a smallest side of at least 1 mm (a flat sheet is refused).
    A mesh that is not watertight is repaired (merge vertices, fill holes, fix winding); if it stays
    open it is kept and reported: signed distances use the generalised winding number, which is
    robust to holes.
    """
    if not np.isfinite(scale) or scale <= 0:
        raise InputError(f"{name}: scale must be a positive number, got {scale}")
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    if len(v) == 0 or len(f) == 0:
        raise InputError(f"{name}: the mesh is empty ({len(v)} vertices, {len(f)} faces)")
    if not np.isfinite(v).all():
        raise InputError(
            f"{name}: the mesh has {int((~np.isfinite(v)).any(1).sum())} vertices with NaN or infinite coordinates"
        )
    if f.min() < 0 or f.max() >= len(v):
        raise InputError(f"{name}: the mesh has faces that index missing vertices")
    v = v * scale
    size = float((v.max(0) - v.min(0)).max())
    if not MIN_SIZE <= size <= MAX_SIZE:
        hint = ""
        for unit, factor in (("millimetres", 1e-3), ("centimetres", 1e-2)):
            if MIN_SIZE <= size * factor <= MAX_SIZE:
                hint = f"; if it is in {unit}, pass --scale {factor * scale:g}"
                break
        raise InputError(
            f"{name}: the largest side of the bounding box is {size * 100:.4g} cm, outside "
            f"{MIN_SIZE * 100:g}–{MAX_SIZE * 100:g} cm (units are metres){hint}"
        )
    out = trimesh.Trimesh(vertices=v, faces=f, process=True)
    # zero-area faces carry no surface: area-weighted point sampling divides by their total area
    out.update_faces(out.area_faces > 0)
    out.remove_unreferenced_vertices()
    if len(out.faces) == 0:
        raise InputError(f"{name}: the mesh has only degenerate (zero-area) faces; export it with real triangles")
    thickness = float(np.min(out.extents))
    if thickness < MIN_THICKNESS:
        raise InputError(
            f"{name}: the mesh is flat ({thickness * 1000:.3g} mm thick, at least {MIN_THICKNESS * 1000:g} mm "
            "needed): a sheet has no inside to grasp; give the object a thickness"
        )
    repaired = False
    if not out.is_watertight:
        trimesh.repair.fill_holes(out)
        trimesh.repair.fix_winding(out)
        repaired = True
    trimesh.repair.fix_normals(out)
    info = MeshInfo(bool(out.is_watertight), repaired, len(out.faces), tuple(float(x) for x in out.extents))
    return out, info


def load_mesh(path: str | Path, scale: float = 1.0) -> tuple[trimesh.Trimesh, MeshInfo]:
    """Read, scale and validate a mesh file."""
    return validate_mesh(read_mesh(path), str(path), scale)
