"""A hand's collision geometry, sampling on it, and the generic rules that derive its point sets from the
MJCF alone (link-local coordinates). A hand's description chooses which rules build its sets
(:class:`evograsp.hand.description.PointRules`); the ShadowHand's own are in :mod:`evograsp.hand.shadow.points`.

All sets are deterministic: random ones come from a seeded generator, the rest from fixed patterns,
so that every process, run and machine computes the same points.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from evograsp.triangles import sample_triangles

CAPSULE, BOX, MESH = int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_MESH)


@dataclass(frozen=True)
class Geom:
    name: str
    body: int  # index into the kinematic tree
    type: int
    size: np.ndarray  # MuJoCo geom_size
    pos: np.ndarray  # (3,) in the body frame
    rot: np.ndarray  # (3, 3) in the body frame
    vertices: np.ndarray | None = None  # mesh vertices in the geom frame
    faces: np.ndarray | None = None

    def to_body(self, pts: np.ndarray) -> np.ndarray:
        return pts @ self.rot.T + self.pos

    def dir_to_body(self, vec: np.ndarray) -> np.ndarray:
        return vec @ self.rot.T

    def area(self) -> float:
        if self.type == CAPSULE:
            r, h = self.size[0], self.size[1]
            return float(4 * np.pi * r * r + 2 * np.pi * r * 2 * h)
        if self.type == BOX:
            x, y, z = 2 * self.size
            return float(2 * (x * y + y * z + x * z))
        tri = self.vertices[self.faces]
        return float(0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum())


def collision_geoms(model: mujoco.MjModel, body_index: dict[int, int]) -> list[Geom]:
    """Geoms that take part in contacts (``contype`` or ``conaffinity`` set) on the tree's bodies."""
    geoms = []
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        if b not in body_index or not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[g])
        verts = faces = None
        if model.geom_type[g] == MESH:
            m = model.geom_dataid[g]
            va, vn = model.mesh_vertadr[m], model.mesh_vertnum[m]
            fa, fn = model.mesh_faceadr[m], model.mesh_facenum[m]
            verts = np.array(model.mesh_vert[va : va + vn], dtype=np.float64)
            faces = np.array(model.mesh_face[fa : fa + fn], dtype=np.int64)
        elif model.geom_type[g] not in (CAPSULE, BOX):
            raise ValueError(f"unsupported collision geom type {model.geom_type[g]} for {model.geom(g).name}")
        geoms.append(
            Geom(
                model.geom(g).name,
                body_index[b],
                int(model.geom_type[g]),
                np.array(model.geom_size[g]),
                np.array(model.geom_pos[g]),
                rot.reshape(3, 3),
                verts,
                faces,
            )
        )
    return geoms


def _sample_capsule(g: Geom, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    r, h = g.size[0], g.size[1]
    a_cyl, a_cap = 2 * np.pi * r * 2 * h, 4 * np.pi * r * r
    on_cyl = rng.random(n) < a_cyl / (a_cyl + a_cap)
    phi = rng.random(n) * 2 * np.pi
    z = (rng.random(n) * 2 - 1) * h
    nrm = np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], 1)
    sph = rng.normal(size=(n, 3))
    sph /= np.linalg.norm(sph, axis=1, keepdims=True)
    centre = np.where(sph[:, 2:3] >= 0, [0, 0, h], [0, 0, -h])
    pts = np.where(on_cyl[:, None], r * nrm + np.stack([0 * z, 0 * z, z], 1), centre + r * sph)
    nrm = np.where(on_cyl[:, None], nrm, sph)
    return pts, nrm


def _sample_box(g: Geom, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    s = g.size
    areas = np.array([s[1] * s[2], s[1] * s[2], s[0] * s[2], s[0] * s[2], s[0] * s[1], s[0] * s[1]])
    face = rng.choice(6, size=n, p=areas / areas.sum())
    axis, sign = face // 2, np.where(face % 2 == 0, 1.0, -1.0)
    pts = (rng.random((n, 3)) * 2 - 1) * s
    pts[np.arange(n), axis] = sign * s[axis]
    nrm = np.zeros((n, 3))
    nrm[np.arange(n), axis] = sign
    return pts, nrm


def _sample_mesh(g: Geom, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    tri = g.vertices[g.faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(cross, axis=1)
    f, pts = sample_triangles(tri, area, n, rng)
    nrm = cross[f] / np.maximum(area[f, None], 1e-12)
    # Convex geom: orient normals away from the centroid.
    out = np.sign(((pts - g.vertices.mean(0)) * nrm).sum(1, keepdims=True))
    return pts, nrm * np.where(out == 0, 1, out)


def sample_geom(g: Geom, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points and their outward normals on a capsule, box or convex mesh, in its geom frame."""
    return {CAPSULE: _sample_capsule, BOX: _sample_box, MESH: _sample_mesh}[g.type](g, n, rng)


#: m: the largest gap between the centres of neighbouring spheres on a capsule's axis. The spheres' union
#: lies inside the capsule and reaches its surface everywhere but between two centres, where it falls short
#: by spacing² / (8 · radius): 0.25 mm on an 8 mm finger capsule.
SPHERE_SPACING = 0.004


def capsule_spheres(geoms: list[Geom], spacing: float = SPHERE_SPACING) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Spheres along the axis of every capsule geom: body index (S,), centres (S, 3) in body frames and
    radii (S,). A capsule is its axis swept by a ball, so ``d(centre) − radius`` over its axis spheres is the
    capsule's own signed distance to an object (to within the spacing's shortfall above), where points
    sampled on its surface miss whatever pokes in between them. Other geoms give none."""
    bodies, centres, radii = [], [], []
    for g in geoms:
        if g.type != CAPSULE:
            continue
        r, h = float(g.size[0]), float(g.size[1])
        z = np.linspace(-h, h, int(np.ceil(2 * h / spacing)) + 1)
        local = np.stack([np.zeros_like(z), np.zeros_like(z), z], 1)
        bodies.append(np.full(len(z), g.body))
        centres.append(g.to_body(local))
        radii.append(np.full(len(z), r))
    if not bodies:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros(0)
    return np.concatenate(bodies), np.concatenate(centres), np.concatenate(radii)


def on_spheres(
    body: np.ndarray, points: np.ndarray, sphere_body: np.ndarray, centres: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    """(N,) whether each body-frame point lies on (or in) the union of its own body's spheres, to 0.5 mm:
    the surface points of a capsule, which its axis spheres stand for."""
    out = np.zeros(len(points), dtype=bool)
    body, points = np.asarray(body), np.asarray(points)
    for b in np.unique(sphere_body):
        on_b = body == b
        if on_b.any():
            sel = sphere_body == b
            gap = np.linalg.norm(points[on_b, None] - centres[None, sel], axis=-1) - radii[None, sel]
            out[on_b] = gap.min(1) < 5e-4
    return out


# --- the generic rules: the point sets from the MJCF alone ------------------------------------------------
#
# What :class:`evograsp.hand.description.PointRules` builds every hand's sets with (the ShadowHand's own
# follow its body names and capsule axes: :mod:`evograsp.hand.shadow.points`). They come from the
# geometry and the kinematics (``finger``: which finger each body is on, from the tree; ``closing``: how a
# body-frame point moves when every flexion joint closes at unit rate, evaluated at the open hand).


def _hull(g: Geom) -> tuple[np.ndarray, np.ndarray]:
    """The convex hull of a mesh geom (MuJoCo collides a mesh's hull, so that is its surface)."""
    import trimesh

    hull = trimesh.Trimesh(g.vertices, g.faces, process=False).convex_hull
    return np.asarray(hull.vertices), np.asarray(hull.faces)


def hull_geoms(geoms: list[Geom]) -> list[Geom]:
    """``geoms`` with every mesh replaced by its convex hull."""
    out = []
    for g in geoms:
        if g.type == MESH:
            v, f = _hull(g)
            g = Geom(g.name, g.body, g.type, g.size, g.pos, g.rot, v, f)
        out.append(g)
    return out


def sample_surface_any(geoms: list[Geom], n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` points with outward normals spread over all collision geoms in proportion to their area,
    each geom getting at least 4 (a hand without a forearm: no geom dominates). Meshes must be convex
    (:func:`hull_geoms`). Returns body index (n,), points (n, 3), normals (n, 3) in body frames."""
    rng = np.random.default_rng(seed)
    areas = np.array([g.area() for g in geoms])
    if n < 4 * len(geoms):
        raise ValueError(f"{n} surface points are fewer than 4 per collision geom ({len(geoms)} geoms)")
    counts = np.maximum(4, np.floor(areas / areas.sum() * n)).astype(int)
    while counts.sum() > n:
        counts[np.argmax(counts)] -= 1
    counts[np.argmax(areas)] += n - counts.sum()
    bodies, pts, nrms = [], [], []
    for g, k in zip(geoms, counts):
        p, nr = sample_geom(g, int(k), rng)
        bodies.append(np.full(int(k), g.body))
        pts.append(g.to_body(p))
        nrms.append(g.dir_to_body(nr))
    return np.concatenate(bodies), np.concatenate(pts), np.concatenate(nrms)


def farthest_points(pts: np.ndarray, k: int) -> np.ndarray:
    """Indices of ``k`` points of ``pts`` spread by farthest-point sampling, from the one nearest the
    centroid (deterministic)."""
    if len(pts) <= k:
        return np.arange(len(pts))
    chosen = [int(np.argmin(np.linalg.norm(pts - pts.mean(0), axis=1)))]
    dist = np.linalg.norm(pts - pts[chosen[0]], axis=1)
    for _ in range(k - 1):
        chosen.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.linalg.norm(pts - pts[chosen[-1]], axis=1))
    return np.array(chosen)


#: a surface point is palmar when its outward normal is within 45° of the way it moves as the hand closes
PALMAR_COS = np.cos(np.pi / 4)
#: a palm point is a contact candidate when its normal is within ~25° of the palm normal and it lies on
#: the palm's front (within this many metres of the foremost such point along the palm normal)
PALM_COS, PALM_FRONT = 0.9, 0.004


def contact_candidates_any(
    body: np.ndarray,
    local: np.ndarray,
    normal: np.ndarray,
    closing: np.ndarray,
    palm_normal_local: np.ndarray,
    per_link: int = 8,
    on_palm: int = 16,
) -> tuple[np.ndarray, np.ndarray]:
    """Contact candidates of any hand from a dense surface sample (body (N,), local and normal (N, 3) in
    body frames) and ``closing`` (N, 3), each point's closing velocity in its body frame (zero on the
    palm and on links no flexion joint moves):

    * on each finger link, ``per_link`` points spread over its palmar side (normal within 45° of the
      closing velocity) — the side that meets an object as the finger closes;
    * on the palm (body 0), ``on_palm`` points spread over its front face (normal along the palm normal).
    """
    bodies, pts = [], []
    speed = np.linalg.norm(closing, axis=1)
    palmar = (normal * closing).sum(1) > PALMAR_COS * np.maximum(speed, 1e-12)
    for b in np.unique(body):
        sel = body == b
        if b == 0:
            along = local[sel] @ palm_normal_local
            front = (normal[sel] @ palm_normal_local > PALM_COS) & (along > along.max() - PALM_FRONT)
            cand, k = local[sel][front], on_palm
        else:
            cand, k = local[sel & palmar & (speed > 1e-9)], per_link
        pick = farthest_points(cand, k)
        bodies.append(np.full(len(pick), b))
        pts.append(cand[pick])
    return np.concatenate(bodies), np.concatenate(pts)


#: a link longer than this gets two more self-penetration keypoints along its longest axis
LONG_LINK = 0.03


def keypoints_any(
    body: np.ndarray, local: np.ndarray, finger: tuple[int, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Self-penetration keypoints of any hand from a surface sample: on each finger link the centre of
    its points' bounding box and, on a link longer than 3 cm, two more at ±¼ of its length along its
    longest axis. ``finger[b]`` is the finger of tree body ``b`` (−1: palm). Returns body index (K,), points
    (K, 3) and a (K, K) boolean mask of the pairs SRF compares (keypoints on different fingers, each pair once)."""
    bodies, pts, fing = [], [], []
    for b in np.unique(body):
        if finger[b] < 0:
            continue
        p = local[body == b]
        lo, hi = p.min(0), p.max(0)
        centre, extent = (lo + hi) / 2, hi - lo
        ks = [centre]
        if extent.max() > LONG_LINK:
            axis = np.eye(3)[int(np.argmax(extent))] * extent.max() / 4
            ks += [centre - axis, centre + axis]
        for k in ks:
            bodies.append(b)
            pts.append(k)
            fing.append(finger[b])
    fing = np.array(fing)
    mask = (fing[:, None] != fing[None, :]) & np.triu(np.ones((len(fing),) * 2, bool), 1)
    return np.array(bodies), np.array(pts), mask
