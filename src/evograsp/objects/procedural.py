"""Procedural objects: seeded families of everyday shapes, generated in code (no files, no downloads).

Families: box, cylinder, sphere, ellipsoid, superquadric, torus, capsule, cone (a frustum), prism,
bottle, mug (a cup with a handle) and handle (a bar on two posts). Each object's largest side is
drawn within 4–15 cm, with varied aspect ratios.

An object is a pure function of ``(split, index)``: the ``train`` and ``heldout`` splits draw from
different seed streams, so a held-out object is never a training object and a set can be extended
without changing the objects already in it. Names are ``proc-<split>-<index>-<family>``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh

from evograsp.errors import InputError

#: largest side of the bounding box, metres
SIZE_RANGE = (0.04, 0.15)
SPLITS = ("train", "heldout")
#: the seed streams of the splits (SeedSequence entropy); changing them changes every object
_SPLIT_SEEDS = {"train": 20261215, "heldout": 91215626}


def _box(rng: np.random.Generator) -> trimesh.Trimesh:
    return trimesh.creation.box(rng.uniform(0.3, 1.0, 3))


def _cylinder(rng: np.random.Generator) -> trimesh.Trimesh:
    return trimesh.creation.cylinder(radius=rng.uniform(0.15, 0.5), height=1.0, sections=40)


def _sphere(rng: np.random.Generator) -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=3, radius=0.5)


def _ellipsoid(rng: np.random.Generator) -> trimesh.Trimesh:
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    mesh.apply_scale(rng.uniform(0.4, 1.0, 3))
    return mesh


def _superquadric(rng: np.random.Generator) -> trimesh.Trimesh:
    """|x/a|^(2/e2) ... : e1, e2 < 1 squarish, ≈ 1 round, > 1 pinched; parametrised on a UV sphere."""
    e1, e2 = rng.uniform(0.2, 1.4, 2)
    axes = rng.uniform(0.4, 1.0, 3) / 2
    sphere = trimesh.creation.uv_sphere(radius=1.0, count=[32, 32])
    v = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1, keepdims=True)
    eta = np.arcsin(np.clip(v[:, 2], -1, 1))
    omega = np.arctan2(v[:, 1], v[:, 0])

    def f(w, m):
        return np.sign(w) * np.abs(w) ** m

    x = axes[0] * f(np.cos(eta), e1) * f(np.cos(omega), e2)
    y = axes[1] * f(np.cos(eta), e1) * f(np.sin(omega), e2)
    z = axes[2] * f(np.sin(eta), e1)
    return trimesh.Trimesh(np.column_stack([x, y, z]), sphere.faces, process=True)


def _torus(rng: np.random.Generator) -> trimesh.Trimesh:
    minor = rng.uniform(0.12, 0.3)
    return trimesh.creation.torus(major_radius=0.5 - minor, minor_radius=minor, major_sections=48, minor_sections=16)


def _capsule(rng: np.random.Generator) -> trimesh.Trimesh:
    r = rng.uniform(0.12, 0.35)
    return trimesh.creation.capsule(height=1.0 - 2 * r, radius=r, count=[24, 24])


def _revolved(r: list[float], z: list[float]) -> trimesh.Trimesh:
    mesh = trimesh.creation.revolve(np.column_stack([r, z]), sections=40)
    mesh.apply_translation([0, 0, -0.5 * max(z)])
    return mesh


def _cone(rng: np.random.Generator) -> trimesh.Trimesh:
    bottom = rng.uniform(0.2, 0.5)
    top = bottom * rng.uniform(0.2, 0.8)
    return _revolved([0, bottom, top, 0], [0, 0, 1.0, 1.0])


def _prism(rng: np.random.Generator) -> trimesh.Trimesh:
    # a cylinder of 3–6 sections is a regular prism
    return trimesh.creation.cylinder(radius=rng.uniform(0.2, 0.5), height=1.0, sections=int(rng.integers(3, 7)))


def _bottle(rng: np.random.Generator) -> trimesh.Trimesh:
    body = rng.uniform(0.14, 0.25)
    neck = body * rng.uniform(0.3, 0.55)
    shoulder = rng.uniform(0.55, 0.75)
    return _revolved([0, body, body, neck, neck, 0], [0, 0, shoulder, shoulder + 0.12, 1.0, 1.0])


def _mug(rng: np.random.Generator) -> trimesh.Trimesh:
    """A cup (a revolved wall with a bottom) and a handle overlapping its side; the judge's convex
    decomposition and the winding-number SDF take the union of the two closed surfaces."""
    r = rng.uniform(0.25, 0.4)
    wall = rng.uniform(0.03, 0.06)
    cup = _revolved([0, r, r, r - wall, r - wall, 0], [0, 0, 1.0, 1.0, 0.08, 0.08])
    minor = rng.uniform(0.035, 0.06)
    major = rng.uniform(0.18, 0.28)
    handle = trimesh.creation.torus(major_radius=major, minor_radius=minor, major_sections=32, minor_sections=12)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([r + major - 2 * minor, 0, 0])
    return trimesh.util.concatenate([cup, handle])


def _handle(rng: np.random.Generator) -> trimesh.Trimesh:
    """A bar on two posts standing on a base plate (a drawer handle)."""
    length, bar_r = 1.0, rng.uniform(0.05, 0.1)
    gap = rng.uniform(0.15, 0.3)
    base = trimesh.creation.box((length, 0.3, 0.06))
    bar = trimesh.creation.cylinder(radius=bar_r, height=length * 0.8, sections=24)
    bar.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    bar.apply_translation([0, 0, gap + 0.03])
    posts = []
    for x in (-0.35, 0.35):
        post = trimesh.creation.cylinder(radius=bar_r * 0.8, height=gap + 0.03, sections=16)
        post.apply_translation([x * length, 0, (gap + 0.03) / 2])
        posts.append(post)
    return trimesh.util.concatenate([base, bar, *posts])


FAMILIES: dict[str, Callable[[np.random.Generator], trimesh.Trimesh]] = {
    "box": _box,
    "cylinder": _cylinder,
    "sphere": _sphere,
    "ellipsoid": _ellipsoid,
    "superquadric": _superquadric,
    "torus": _torus,
    "capsule": _capsule,
    "cone": _cone,
    "prism": _prism,
    "bottle": _bottle,
    "mug": _mug,
    "handle": _handle,
}


@dataclass(frozen=True)
class ProceduralSpec:
    split: str
    index: int
    family: str
    size: float  # largest side, metres

    @property
    def name(self) -> str:
        return f"proc-{self.split}-{self.index:04d}-{self.family}"


def _rng(split: str, index: int) -> np.random.Generator:
    if split not in SPLITS:
        raise InputError(f"procedural split must be one of {', '.join(SPLITS)}, got '{split}'")
    if index < 0:
        raise InputError(f"procedural object index must be non-negative, got {index}")
    return np.random.default_rng(np.random.SeedSequence([_SPLIT_SEEDS[split], index]))


def procedural_spec(split: str, index: int) -> ProceduralSpec:
    rng = _rng(split, index)
    family = list(FAMILIES)[index % len(FAMILIES)]
    return ProceduralSpec(split, index, family, float(rng.uniform(*SIZE_RANGE)))


def procedural_mesh(split: str, index: int) -> tuple[ProceduralSpec, trimesh.Trimesh]:
    """The ``index``-th object of ``split``: families in turn, shape and size drawn from its seed."""
    spec = procedural_spec(split, index)
    rng = _rng(split, index)
    rng.uniform(*SIZE_RANGE)  # the size draw of procedural_spec
    mesh = FAMILIES[spec.family](rng)
    # a random orientation of the shape's own axes, so the families are not all upright in the frame
    rot = trimesh.transformations.random_rotation_matrix(rng.uniform(size=3))
    mesh.apply_transform(rot)
    mesh.apply_translation(-mesh.bounding_box.centroid)
    mesh.apply_scale(spec.size / float(mesh.extents.max()))
    return spec, mesh


def procedural_meshes(split: str, count: int, start: int = 0) -> list[tuple[ProceduralSpec, trimesh.Trimesh]]:
    return [procedural_mesh(split, i) for i in range(start, start + count)]
