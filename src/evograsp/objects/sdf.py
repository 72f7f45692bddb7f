"""A voxel signed-distance grid of an object, queried in batches with gradients via ``grid_sample``.

Exact distances come from libigl's ``signed_distance`` with the fast generalised winding number for
the sign (robust to meshes that are not watertight). Negative is inside.

Resolution: the default voxel is 2 mm with a margin of 4 cm around the object; trilinear
interpolation of a distance field is exact on planes and errs mostly at edges and thin parts. The
measured error against exact distances is in docs/FORMAT.md (``python bench/bench_sdf.py``).
Outside the grid we add the distance to the grid box, an upper bound that is exact far away along
the box normal and only used for points > 4 cm from the object.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import igl
import numpy as np
import torch
import torch.nn.functional as F
import trimesh
from scipy import ndimage

DEFAULT_VOXEL = 0.002
DEFAULT_MARGIN = 0.04
MAX_CELLS = 160
#: m: nodes this close to the object (or inside) get the convex pieces' distance (SDFGrid.with_pieces)
COLLISION_BAND = 0.015


def exact_sdf(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Exact signed distances (N,) of points (N, 3) to ``mesh``; negative inside."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    s, _, closest, _ = igl.signed_distance(
        points,
        np.ascontiguousarray(mesh.vertices, dtype=np.float64),
        np.ascontiguousarray(mesh.faces, dtype=np.int64),
        sign_type=igl.SIGNED_DISTANCE_TYPE_FAST_WINDING_NUMBER,
    )
    # libigl returns (1 - 2|w|) * distance for this sign type (libigl #1060, #2348), not ±distance:
    # off by ~0.2 % on closed meshes, by tens of percent on open ones and ×3 where convex pieces
    # overlap (w = 2). Keep only its sign; the magnitude is the exact distance to the closest point.
    dist = np.linalg.norm(points - closest, axis=1)
    return np.where(s < 0, -dist, dist)


def grid_sdf(mesh: trimesh.Trimesh, axes: list[np.ndarray]) -> np.ndarray:
    """:func:`exact_sdf` at the points of the grid ``axes`` (three 1-D arrays) → (nx, ny, nz).

    Same values, fewer winding-number queries (the costly part on many meshes): on a closed mesh the
    winding number only changes across the surface, and two neighbouring grid points that are both
    farther than h/2 from it (h the largest spacing) have no surface between them, so each connected
    region of such points has one sign. We query the points near the surface and the deepest point of
    each region, typically 1–2 % of the grid. Open meshes are queried everywhere.
    """
    shape = tuple(len(a) for a in axes)
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    if not mesh.is_watertight:
        return exact_sdf(mesh, pts).reshape(shape)
    verts = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    _, _, closest = igl.point_mesh_squared_distance(pts, verts, faces)
    dist = np.linalg.norm(pts - closest, axis=1)
    h = max(float(a[1] - a[0]) for a in axes)
    far = (dist > h / 2).reshape(shape)
    labels, n = ndimage.label(far)
    deepest = np.array(ndimage.maximum_position(dist.reshape(shape), labels, np.arange(1, n + 1)), dtype=np.int64)
    deepest = np.ravel_multi_index(deepest.reshape(-1, 3).T, shape)
    near = np.flatnonzero(~far)
    w = igl.fast_winding_number(verts, faces, pts[np.concatenate([near, deepest])])
    inside = np.abs(w) > 0.5  # libigl's rule for the fast-winding-number sign: 1 - 2|w| < 0
    sign = np.concatenate([[1.0], np.where(inside[len(near) :], -1.0, 1.0)])[labels.reshape(-1)]
    sign[near] = np.where(inside[: len(near)], -1.0, 1.0)
    return (sign * dist).reshape(shape)


def pieces_distance(
    parts: list[tuple[np.ndarray, np.ndarray]], points: torch.Tensor, chunk: int = 200_000
) -> torch.Tensor:
    """Signed distance (N,) from points (N, 3) to the union of convex pieces (vertices, faces): each piece's
    farthest face plane, the least over pieces. Exact inside a piece (the depth to its nearest face); outside,
    a lower bound that is exact wherever the nearest feature is a face (off a piece's edges and corners
    it reads closer than the truth, so a push against it errs on the side of clearance)."""
    out = torch.full((len(points),), float("inf"), dtype=points.dtype)
    for v, f in parts:
        tri = torch.as_tensor(np.asarray(v)[np.asarray(f)], dtype=points.dtype)
        n = torch.linalg.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = torch.linalg.vector_norm(n, dim=-1)
        keep = length > 1e-12  # degenerate faces have no plane
        n = n[keep] / length[keep, None]
        if len(n) == 0:
            continue
        b = (n * tri[keep, 0]).sum(-1)
        # orient every plane outward, whatever the winding: the piece's centre lies on its inner side
        flip = (n @ torch.as_tensor(np.asarray(v).mean(0), dtype=points.dtype)) > b
        n, b = torch.where(flip[:, None], -n, n), torch.where(flip, -b, b)
        for c in range(0, len(points), chunk):
            sd = torch.addmm(-b, points[c : c + chunk], n.T).amax(-1)
            out[c : c + chunk] = torch.minimum(out[c : c + chunk], sd)
    return out


@dataclass(frozen=True)
class SDFGrid:
    """Signed distances on a regular grid: ``values`` (nx, ny, nz), cell corners from ``lo`` to ``hi``."""

    values: torch.Tensor
    lo: torch.Tensor  # (3,)
    hi: torch.Tensor  # (3,)

    @staticmethod
    def from_mesh(mesh: trimesh.Trimesh, voxel: float = DEFAULT_VOXEL, margin: float = DEFAULT_MARGIN) -> SDFGrid:
        lo = mesh.bounds[0] - margin
        hi = mesh.bounds[1] + margin
        n = np.clip(np.ceil((hi - lo) / voxel).astype(int) + 1, 8, MAX_CELLS)
        axes = [np.linspace(lo[i], hi[i], n[i]) for i in range(3)]
        values = grid_sdf(mesh, axes)
        return SDFGrid(
            torch.tensor(values, dtype=torch.float32),
            torch.tensor(lo, dtype=torch.float32),
            torch.tensor(hi, dtype=torch.float32),
        )

    def with_pieces(self, parts: list[tuple[np.ndarray, np.ndarray]], band: float = COLLISION_BAND) -> SDFGrid:
        """This grid's distance to the union of the object and its convex pieces — the object as the
        simulator collides it (MuJoCo takes each piece's hull): at each node the lesser of the two, where
        the object's distance is under ``band`` (farther nodes keep the object's distance: the pieces
        hug the surface, and there only the grasp-relevant band matters)."""
        axes = [torch.linspace(float(self.lo[i]), float(self.hi[i]), n) for i, n in enumerate(self.values.shape)]
        values = self.values.clone()
        for v, f in parts:
            # only the nodes within ``band`` of the piece's box: farther ones are farther from it than
            # ``band`` (and there the planes' lower bound would understate the distance)
            lo, hi = np.asarray(v).min(0) - band, np.asarray(v).max(0) + band
            sel = [torch.nonzero((a >= lo[i]) & (a <= hi[i])).squeeze(1) for i, a in enumerate(axes)]
            if any(len(k) == 0 for k in sel):
                continue
            block = values[sel[0][0] : sel[0][-1] + 1, sel[1][0] : sel[1][-1] + 1, sel[2][0] : sel[2][-1] + 1]
            near = block < band
            if not bool(near.any()):
                continue
            pts = torch.stack(torch.meshgrid(*(a[k] for a, k in zip(axes, sel)), indexing="ij"), -1)[near]
            block[near] = torch.minimum(block[near], pieces_distance([(v, f)], pts.to(values.dtype)))
        return SDFGrid(values, self.lo, self.hi)

    @property
    def voxel(self) -> torch.Tensor:
        return (self.hi - self.lo) / (torch.tensor(self.values.shape, dtype=self.lo.dtype) - 1)

    def to(self, dtype=None, device=None) -> SDFGrid:
        return SDFGrid(self.values.to(device, dtype), self.lo.to(device, dtype), self.hi.to(device, dtype))

    @functools.cached_property
    def _zyx(self) -> torch.Tensor:
        # grid_sample reads a point's (x, y, z) as (W, H, D): hand it the values indexed (z, y, x), once,
        # rather than flipping every query point.
        return self.values.permute(2, 1, 0).contiguous()[None, None]

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """Signed distance at points (..., 3) → (...), differentiable in the points."""
        shape = points.shape[:-1]
        p = points.reshape(1, 1, 1, -1, 3)  # grid_sample is faster with the points along W than along D
        lo, hi = self.lo.to(p.dtype), self.hi.to(p.dtype)
        # (p - lo) * scale - 1 in one pass; "border" padding clamps points outside the grid to its faces
        scale = 2 / (hi - lo)
        g = torch.addcmul(-1 - lo * scale, p, scale)
        vals = F.grid_sample(self._zyx.to(p.dtype), g, mode="bilinear", padding_mode="border", align_corners=True)
        vals = vals.reshape(-1)
        if vals.numel() and self._leaves_grid(p.detach().reshape(-1, 3), lo, hi):
            vals = vals + torch.linalg.vector_norm(p - torch.clamp(p, lo, hi), dim=-1).reshape(-1)
        return vals.reshape(shape)

    def select_rows(self, rows: torch.Tensor) -> SDFGrid:
        """The distance for some rows of a batch of grasps (:meth:`BoundSDF.select_rows`): one object, the same grid."""
        return self

    @staticmethod
    def _leaves_grid(p: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor) -> bool:
        # per-axis extremes in one pass (a (N, 3) comparison mask reduced over its last axis is slower);
        # when no point is outside, the distance-to-the-grid term is skipped, forward and backward
        low, high = torch.aminmax(p, dim=0)
        return bool((low < lo).any() | (high > hi).any())

    def _box_at_most(self, level: float) -> tuple[torch.Tensor, torch.Tensor] | None:
        # Trilinear interpolation is a convex combination of a cell's 8 nodes, so the distance can be
        # ≤ level only within one cell of a node whose value is ≤ level (None: no such node). Cached per level.
        boxes = self.__dict__.setdefault("_boxes", {})
        if level not in boxes:
            near = torch.nonzero(self.values <= level)
            cell = self.voxel
            boxes[level] = (
                None if len(near) == 0 else (self.lo + (near.amin(0) - 1) * cell, self.lo + (near.amax(0) + 1) * cell)
            )
        return boxes[level]

    def _in_box(self, points: torch.Tensor, level: float) -> torch.Tensor | None:
        """Indices into ``points.reshape(-1, 3)`` of the points that may be ≤ ``level`` (None: none can)."""
        box = self._box_at_most(level)
        if box is None:
            return None
        lo, hi = (b.to(points.dtype) for b in box)
        x, y, z = points.unbind(-1)  # per coordinate: reducing a last axis of 3 is slow
        inside = (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1]) & (z >= lo[2]) & (z <= hi[2])
        return torch.nonzero(inside.reshape(-1)).squeeze(1)

    def below(self, points: torch.Tensor, level: float) -> torch.Tensor:
        """Mask (...) of the points (..., 3) whose distance is below ``level``, looking up only the points
        that can be (exact, no gradient): most of a hand's points are far from the object."""
        with torch.no_grad():
            out = torch.zeros(points.shape[:-1].numel(), dtype=torch.bool, device=points.device)
            idx = self._in_box(points, level)
            if idx is not None and len(idx):
                out[idx] = self(points.reshape(-1, 3).index_select(0, idx)) < level
            return out.reshape(points.shape[:-1])

    def deepest(self, points: torch.Tensor) -> torch.Tensor:
        """Index (B,) of the point of least distance in each row of ``points`` (B, N, 3): exact wherever
        that distance is ≤ 0, otherwise some point outside the object. No gradient. Points that cannot
        be inside the object are not looked up, which makes this several times faster than
        ``self(points).argmin(-1)`` on a hand, most of whose points are away from the object."""
        with torch.no_grad():
            idx = self._in_box(points, 0.0)
            if idx is None:
                return torch.zeros(points.shape[0], dtype=torch.long, device=points.device)
            d = torch.full((points.shape[:-1].numel(),), float("inf"), dtype=points.dtype, device=points.device)
            d[idx] = self(points.reshape(-1, 3).index_select(0, idx))
            return d.reshape(points.shape[:-1]).argmin(-1)


def _by_object(index: torch.Tensor, points: torch.Tensor, query) -> torch.Tensor:
    """``query(k, points of the rows whose object is k)`` for each object k in ``index`` (B,), results
    put back in row order: one gather and one scatter whatever the number of objects."""
    order = torch.argsort(index, stable=True)
    keys, counts = torch.unique_consecutive(index[order], return_counts=True)
    parts = torch.split(points[order], counts.tolist())
    out = torch.cat([query(k, part) for k, part in zip(keys.tolist(), parts)])
    return out[torch.argsort(order)]


class SDFBank:
    """Several objects' grids queried together: ``bank(points (B, N, 3), index (B,))`` → (B, N).

    Grasps are grouped by object, one ``grid_sample`` per distinct object in the batch.
    """

    def __init__(self, grids: list[SDFGrid]):
        self.grids = list(grids)

    def __len__(self) -> int:
        return len(self.grids)

    def to(self, dtype=None, device=None) -> SDFBank:
        return SDFBank([g.to(dtype, device) for g in self.grids])

    def __call__(self, points: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
        return _by_object(index, points, lambda k, p: self.grids[k](p))

    def bind(self, index: torch.Tensor) -> BoundSDF:
        """A ``distance(points)`` callable for grasps whose objects are ``index`` (B,)."""
        return BoundSDF(self, index)


class BoundSDF:
    """The distance of a batch of grasps of (possibly) different objects: ``self(points (B, N, 3))`` → (B, N),
    with :meth:`SDFGrid.deepest` per object as :meth:`deepest`."""

    def __init__(self, bank: SDFBank, index: torch.Tensor):
        self.bank, self.index = bank, index

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        return self.bank(points, self.index)

    def below(self, points: torch.Tensor, level: float) -> torch.Tensor:
        return _by_object(self.index, points, lambda k, p: self.bank.grids[k].below(p, level))

    def select_rows(self, rows: torch.Tensor) -> BoundSDF:
        """The distance for the grasps ``rows`` (M,) of this batch, in that order (rows may repeat)."""
        return BoundSDF(self.bank, self.index[rows])

    def deepest(self, points: torch.Tensor) -> torch.Tensor:
        return _by_object(self.index, points, lambda k, p: self.bank.grids[k].deepest(p))
