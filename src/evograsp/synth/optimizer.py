"""An optimizer proposer: grasps for any hand on any object from random starts, with no dataset.

DexGraspNet-style (Wang et al., ICRA 2023): each grasp starts from a random hand around the object and
descends, batched with Adam, a weighted sum of differentiable energies (all per grasp, metres unless said):

* ``contact``: for each finger, a soft minimum (temperature :data:`CONTACT_TEMPERATURE`) of the
  unsigned distance |d| of its palmar contact candidates to the object's surface, summed over fingers —
  every finger is pulled onto the object with the part of it that is nearest;
* ``penetration``: the depth of the hand's surface points inside the object, Σ max(0, −d), plus the
  depth of a fixed subset of the object's surface points inside the hand's collision geometry (boxes,
  capsules, convex meshes, exact), so neither a thin link nor a corner can pass through the other;
* ``self_penetration``: SRF (:func:`evograsp.physics.terms.srf`), keypoints of different fingers closer
  than 2 cm;
* ``joint_limits``: Σ max(0, q − upper) + max(0, lower − q), radians;
* ``force_closure``: DexGraspNet's ‖G c‖ with the fingers' contact points x_f (their soft-min points)
  and the object's outward normals n_f there (SDF gradient, a constant for the step): G c = (Σ n_f,
  Σ (x_f − o) × n_f), the net force and torque of unit normal forces, zero for a grasp that
  balances; o is the centroid of the object's surface points.

Random starts (deterministic per ``seed``): a surface point of the object and its normal n; the palm
normal turned towards −n within :data:`APPROACH_CONE`, a random roll about it; the hand's grasp centre
(the mean of its contact candidates at the open hand) :data:`START_DISTANCE` off the surface along n;
the joints at the open hand, flexion joints curled a little towards closing, the rest jittered.
The returned joints are clamped to the limits and the energies are those of the returned poses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
import torch

from evograsp.errors import InputError
from evograsp.hand.geometry import CAPSULE, MESH
from evograsp.hand.model import HandModel, finger_groups
from evograsp.objects import GraspObject
from evograsp.physics.terms import srf
from evograsp.pose import make_pose, rot6d_to_matrix

ENERGIES = ("contact", "penetration", "self_penetration", "joint_limits", "force_closure")
#: m: the soft minimum over a finger's candidates; a few mm lets the nearest few share the pull
CONTACT_TEMPERATURE = 0.005
#: rad: the palm normal points at the object's surface within this cone
APPROACH_CONE = math.radians(30.0)
#: m: range of the grasp centre's start distance from the surface
START_DISTANCE = (0.02, 0.04)
#: rad: flexion joints start curled by up to this much towards closing; the other joints are jittered by
#: a normal of this standard deviation
START_CURL, START_JITTER = 0.3, 0.1
#: object surface points tested against the hand's geometry
OBJECT_POINTS = 256
#: m: finite-difference step of the SDF gradient (contact normals)
NORMAL_STEP = 0.002


@dataclass(frozen=True)
class EnergyWeights:
    """Weights of the energies (DexGraspNet's proportions; metres, so distances are weighted ~100)."""

    contact: float = 100.0
    penetration: float = 300.0
    self_penetration: float = 10.0
    joint_limits: float = 10.0
    force_closure: float = 1.0

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InputError(f"energy weight {f.name} must be a finite number ≥ 0, got {v!r}")


@dataclass(frozen=True)
class StepSizes:
    """Adam learning rates: about the size of one step of each part of the pose."""

    translation: float = 0.002  # m
    rotation: float = 0.01  # rot6d units (≈ rad)
    joints: float = 0.02  # rad

    def __post_init__(self):
        for f in fields(self):
            if not getattr(self, f.name) > 0:
                raise InputError(f"step size {f.name} must be positive, got {getattr(self, f.name)!r}")


# --- the hand's collision geometry as exact inside-depth functions ----------------------------------------


@dataclass(frozen=True)
class _Solids:
    """The hand's convex collision geoms grouped by shape, in their bodies' frames (for the depth of
    object points inside the hand): plane sets (boxes and convex meshes, grouped by plane count) and
    capsules. Each group: body (G,), pos (G, 3), rot (G, 3, 3), bounding radius (G,), then its shape."""

    planes: tuple[tuple[torch.Tensor, ...], ...]  # … normals (G, F, 3), offsets (G, F)
    capsules: tuple[torch.Tensor, ...] | None  # … radius (G,), half length (G,)


def _solids(hand: HandModel) -> _Solids:
    import trimesh

    groups: dict[int, list] = {}
    caps = []
    for g in hand.geoms:
        if g.type == CAPSULE:
            caps.append((g.body, g.pos, g.rot, g.size[0] + g.size[1], g.size[0], g.size[1]))
            continue
        if g.type == MESH:
            hull = trimesh.Trimesh(g.vertices, g.faces, process=False).convex_hull
            nrm = np.asarray(hull.face_normals)
            off = (nrm * hull.triangles[:, 0]).sum(1)
            # the hull's planes are in the geom frame about its origin: bound it by its farthest vertex
            reach = float(np.linalg.norm(hull.vertices, axis=1).max())
        else:  # box: six planes
            nrm = np.concatenate([np.eye(3), -np.eye(3)])
            off = np.concatenate([g.size, g.size])
            reach = float(np.linalg.norm(g.size))
        groups.setdefault(len(nrm), []).append((g.body, g.pos, g.rot, reach, nrm, off))
    dt = hand.dtype

    def stack(items, k):
        return torch.as_tensor(np.stack([np.asarray(it[k]) for it in items]), dtype=dt)

    def group(items):
        return (torch.tensor([it[0] for it in items]),) + tuple(stack(items, k) for k in range(1, len(items[0])))

    return _Solids(tuple(group(items) for items in groups.values()), group(caps) if caps else None)


def _depth_in_hand(solids: _Solids, frames, points: torch.Tensor) -> torch.Tensor:
    """Per grasp, Σ over ``points`` (P, 3) and the hand's geoms of each point's depth inside each geom → (B,).

    Only the (grasp, geom, point) triples within a geom's bounding sphere are evaluated (found without
    autograd): on a typical hand and object a few per cent of them, which is what makes this affordable."""
    brot, bpos = frames
    out = brot.new_zeros(brot.shape[0])
    for kind, solid in [("planes", s) for s in solids.planes] + [("capsule", solids.capsules)]:
        if solid is None:
            continue
        body, pos, rot, reach = solid[:4]
        with torch.no_grad():
            centre = bpos[:, body] + (brot[:, body] @ pos[..., None])[..., 0]  # (B, G, 3)
            near = torch.cdist(centre, points[None].expand(len(centre), -1, -1)) < reach[None, :, None]
            b, g, p = torch.nonzero(near, as_tuple=True)
        if len(b) == 0:
            continue
        r = brot[b, body[g]] @ rot[g]  # (K, 3, 3) geom orientation
        c = bpos[b, body[g]] + (brot[b, body[g]] @ pos[g][..., None])[..., 0]
        local = ((points[p] - c)[:, None] @ r)[:, 0]  # (K, 3) in the geom frame
        if kind == "planes":
            nrm, off = solid[4], solid[5]
            depth = torch.relu(-((nrm[g] @ local[..., None])[..., 0] - off[g]).amax(-1))
        else:
            radius, half = solid[4], solid[5]
            z = torch.minimum(torch.maximum(local[:, 2], -half[g]), half[g])
            axis = torch.stack([torch.zeros_like(z), torch.zeros_like(z), z], -1)
            depth = torch.relu(radius[g] - ((local - axis).pow(2).sum(-1) + 1e-12).sqrt())
        out = out.index_add(0, b, depth)
    return out


def _depth_in_object(sdf, bounds: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Per grasp, Σ max(0, −d) over hand points (B, N, 3) → (B,); only points within the object's
    bounds (2, 3) are looked up (the others cannot be inside)."""
    flat = points.reshape(-1, 3)
    with torch.no_grad():
        inside = ((flat >= bounds[0]) & (flat <= bounds[1])).all(-1)
        idx = torch.nonzero(inside).squeeze(1)
    depth = torch.relu(-sdf(flat.index_select(0, idx)))
    return points.new_zeros(points.shape[0]).index_add(0, idx // points.shape[1], depth)


# --- fingers and starts -----------------------------------------------------------------------------------


def _rotation_towards(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Rotations (B, 3, 3) taking unit vector ``a`` (3,) onto unit vectors ``b`` (B, 3) (Rodrigues)."""
    a = a.expand_as(b)
    v = torch.linalg.cross(a, b, dim=-1)
    c = (a * b).sum(-1)
    vx = torch.zeros(b.shape[:-1] + (3, 3), dtype=b.dtype)
    vx[..., 0, 1], vx[..., 0, 2], vx[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    vx = vx - vx.transpose(-1, -2)
    eye = torch.eye(3, dtype=b.dtype).expand_as(vx)
    # a antiparallel to b: a half turn about any axis normal to a
    flip = (c < -1 + 1e-6)[..., None, None]
    k = 1.0 / (1.0 + c).clamp_min(1e-6)
    rot = eye + vx + vx @ vx * k[..., None, None]
    perp = torch.linalg.cross(a, torch.tensor([1.0, 0.0, 0.0], dtype=b.dtype).expand_as(a), dim=-1)
    perp = torch.where(perp.norm(dim=-1, keepdim=True) < 1e-3, torch.tensor([0.0, 1.0, 0.0], dtype=b.dtype), perp)
    perp = torch.nn.functional.normalize(perp, dim=-1)
    half = 2 * perp[..., :, None] * perp[..., None, :] - eye
    return torch.where(flip, half, rot)


def _about(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    from evograsp.pose import axis_angle_to_matrix

    return axis_angle_to_matrix(axis, angle)


def random_starts(hand: HandModel, obj: GraspObject, num: int, generator: torch.Generator) -> torch.Tensor:
    """(num, pose_dim) start poses around ``obj`` (see the module docstring)."""
    dt = hand.dtype
    desc = hand.description
    pts, nrm = obj.points.to(dt), obj.normals.to(dt)
    pick = torch.randint(len(pts), (num,), generator=generator)
    p, n = pts[pick], torch.nn.functional.normalize(nrm[pick], dim=-1)
    # approach direction: −n tilted by up to APPROACH_CONE
    tilt = torch.rand(num, generator=generator, dtype=dt) * APPROACH_CONE
    side = torch.nn.functional.normalize(torch.randn(num, 3, generator=generator, dtype=dt), dim=-1)
    side = torch.nn.functional.normalize(side - (side * n).sum(-1, keepdim=True) * n, dim=-1)
    approach = torch.nn.functional.normalize(-n * torch.cos(tilt)[:, None] + side * torch.sin(tilt)[:, None], dim=-1)
    palm = torch.tensor(desc.palm_normal, dtype=dt)
    roll = torch.rand(num, generator=generator, dtype=dt) * 2 * math.pi
    rot = _about(approach, roll) @ _rotation_towards(palm, approach)
    # joints: open hand, flexion joints curled a little, the rest jittered
    lo, hi = hand.joint_lower, hand.joint_upper
    q = torch.tensor(desc.open_joints, dtype=dt).expand(num, -1).clone()
    q = q + START_JITTER * torch.randn(num, hand.num_joints, generator=generator, dtype=dt)
    flex = list(desc.flexion_joints)
    curl = torch.rand(num, len(flex), generator=generator, dtype=dt) * START_CURL
    q[:, flex] = torch.tensor([desc.open_joints[i] for i in flex], dtype=dt) + curl * torch.tensor(
        desc.closing_sign, dtype=dt
    )
    q = torch.minimum(torch.maximum(q, lo), hi)
    # the grasp centre (mean contact candidate of the open hand, root frame) START_DISTANCE off the surface
    q_open = torch.minimum(torch.maximum(torch.tensor(desc.open_joints, dtype=dt), lo), hi)
    open_pose = make_pose(torch.zeros(1, 3, dtype=dt), torch.eye(3, dtype=dt)[None], q_open[None])
    centre = hand.contact_points(open_pose)[0].mean(0)
    d0, d1 = START_DISTANCE
    dist = d0 + (d1 - d0) * torch.rand(num, generator=generator, dtype=dt)
    t = p + n * dist[:, None] - (rot @ centre[:, None])[..., 0]
    return make_pose(t, rot, q)


# --- energies and the descent -----------------------------------------------------------------------------


def _normals(sdf, x: torch.Tensor) -> torch.Tensor:
    """Outward unit normals (…, 3) of the SDF at ``x`` by central differences (no gradient)."""
    with torch.no_grad():
        h = NORMAL_STEP
        eye = torch.eye(3, dtype=x.dtype) * h
        grad = torch.stack([sdf(x + eye[k]) - sdf(x - eye[k]) for k in range(3)], -1)
        return torch.nn.functional.normalize(grad, dim=-1)


def energies(
    hand: HandModel,
    pose: torch.Tensor,
    obj: GraspObject,
    groups: list[torch.Tensor],
    solids: _Solids,
    object_points: torch.Tensor,
    centre: torch.Tensor,
    bounds: torch.Tensor,
) -> dict[str, torch.Tensor]:
    """The five energies of poses (B, pose_dim) on ``obj``, each (B,); ``bounds`` (2, 3): the object's
    box with a margin."""
    sdf = obj.sdf
    frames = hand.link_frames(pose)
    contacts = hand.contact_points(pose, frames)  # (B, C, 3)
    dist = sdf(contacts).abs()
    contact, xs = [], []
    for idx in groups:
        d = dist[:, idx]
        w = torch.softmax(-d / CONTACT_TEMPERATURE, -1)
        contact.append((w * d).sum(-1))
        xs.append((w[..., None] * contacts[:, idx]).sum(1))
    x = torch.stack(xs, 1)  # (B, F, 3) each finger's contact point
    n = _normals(sdf, x)
    force = n.sum(1)
    torque = torch.linalg.cross(x - centre, n, dim=-1).sum(1)
    fc = (force.pow(2).sum(-1) + torque.pow(2).sum(-1) + 1e-12).sqrt()
    surface = hand.surface_points(pose, frames)
    pen = _depth_in_object(sdf, bounds, surface) + _depth_in_hand(solids, frames, object_points)
    q = pose[:, 9:]
    limits = (torch.relu(q - hand.joint_upper) + torch.relu(hand.joint_lower - q)).sum(-1)
    return {
        "contact": torch.stack(contact, -1).sum(-1),
        "penetration": pen,
        "self_penetration": srf(hand, pose, frames=frames),
        "joint_limits": limits,
        "force_closure": fc,
    }


def optimize_grasps(
    hand: HandModel,
    obj: GraspObject,
    num: int,
    seed: int = 0,
    steps: int = 200,
    weights: EnergyWeights | None = None,
    step_sizes: StepSizes | None = None,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """``num`` grasps of ``hand`` on ``obj`` by ``steps`` Adam steps on the weighted energies from random
    starts (module docstring). Deterministic per ``seed`` (on one thread).

    Returns poses (num, hand.pose_dim) in the object frame (joints within the limits) and the final
    energies of each grasp: the five of :data:`ENERGIES` and their weighted sum ``total``, each (num,).
    """
    if num < 1 or steps < 0:
        raise InputError(f"optimize_grasps needs num ≥ 1 and steps ≥ 0, got num={num}, steps={steps}")
    weights = EnergyWeights() if weights is None else weights
    step_sizes = StepSizes() if step_sizes is None else step_sizes
    dt = hand.dtype
    gen = torch.Generator().manual_seed(int(seed))
    start = random_starts(hand, obj, num, gen)
    groups = finger_groups(hand)
    solids = _solids(hand)
    pick = torch.randperm(len(obj.points), generator=gen)[:OBJECT_POINTS]
    object_points = obj.points.to(dt)[pick]
    centre = obj.points.to(dt).mean(0)
    margin = 2 * float(obj.sdf.voxel.max())  # the grid's interpolation reaches about a cell past the surface
    bounds = torch.tensor(np.array(obj.mesh.bounds), dtype=dt) + torch.tensor([[-margin], [margin]], dtype=dt)
    t = start[:, :3].clone().requires_grad_(True)
    r = start[:, 3:9].clone().requires_grad_(True)
    q = start[:, 9:].clone().requires_grad_(True)
    opt = torch.optim.Adam(
        [
            {"params": [t], "lr": step_sizes.translation},
            {"params": [r], "lr": step_sizes.rotation},
            {"params": [q], "lr": step_sizes.joints},
        ]
    )

    def weighted(e: dict[str, torch.Tensor]) -> torch.Tensor:
        return sum(getattr(weights, k) * e[k] for k in ENERGIES)

    with torch.enable_grad():
        for _ in range(steps):
            opt.zero_grad(set_to_none=True)
            e = energies(hand, torch.cat([t, r, q], 1), obj, groups, solids, object_points, centre, bounds)
            weighted(e).sum().backward()  # grasps are independent: the sum's gradient is each one's own
            opt.step()
    with torch.no_grad():
        # a clean rot6d (orthonormal columns) and joints within the limits
        rot = rot6d_to_matrix(r)
        pose = make_pose(t, rot, hand.clamp_joints(q)).detach()
        final = energies(hand, pose, obj, groups, solids, object_points, centre, bounds)
        final["total"] = weighted(final)
    return pose, {k: v.detach() for k, v in final.items()}
