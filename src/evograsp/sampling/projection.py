"""Projection of sampled grasps out of the object: the output's last step, so a hand can take it.

A generated hand that sinks into the object is not a grasp a robot can execute (protocol v2 fails it
as generated), and one whose fingers hover off the object holds nothing. The projection moves each
grasp's root translation and joint angles, a few Adam steps from where the sampler left them, to minimise

    w_sphere · Σ_spheres max(0, margin + r − d(s))²  +  Σ_points max(0, margin − d(p))²
        +  w_contact · Σ_near-contacts max(0, d(c) − margin)²
        +  w_reach · Σ_fingers-within-reach max(0, min_{c ∈ finger} |d(c)| − margin)²

over the spheres s of radius r along the hand's capsules' axes (``HandModel.spheres``), its surface
points p off the capsules (``HandModel.uncovered``: on its boxes and meshes) and its palmar contact
candidates c (d: the object's signed distance, negative inside). The spheres give a capsule's depth
exactly (to 0.25 mm), where points sampled on it miss what pokes in between them: on DexGraspBench's
example objects the ShadowHand's 2048 surface points read its grasps 1.3 mm less deep in the convex
pieces than MuJoCo's contacts, the spheres within 0.05 mm (correlation 0.99 per grasp). With the spheres
a capsule's own surface points are not needed: the projection evaluates 880 points and 146 spheres a
ShadowHand instead of 2048 points. ``w_sphere`` (:data:`SPHERE_WEIGHT`, 10) makes the spheres' push
outweigh the pulls, so a capsule ends outside rather than where push and pull balance. The first two
terms push every sphere and point that is inside, or closer than ``margin``, out along the SDF
gradient; the third keeps the pads within ``near`` of the surface from drifting further
than ``margin`` off it, so the hand backs out of the object without letting go of it; the fourth brings
each finger whose nearest pad is within ``reach`` onto the surface (DexGraspNet's contact energy, one
pad a finger), so a grasp that was a few millimetres short of touching ends touching. The pulls and the
push meet at ``margin``, so they never pull against each other. The rotation is kept. Joints stay within
their limits. Stateless and batched; differentiable terms only, no simulator.

With a table under the object (``table``: each grasp's plane height, normal +z, object frame) the energy also
has ``TABLE_WEIGHT · Σ_points max(0, h + TABLE_MARGIN − z(p))²``: every surface point, the forearm's too, is
pushed above the plane (the rotation is kept, so a hand whose forearm dips under it rises as a whole).

``d`` is whatever distance the caller passes; :class:`~evograsp.sampling.GraspSampler` passes the
object's :attr:`~evograsp.objects.GraspObject.collision_sdf` (mesh and convex pieces together), the
object as every judge collides it.

:func:`rank_key` ranks the projected grasps when the sampler over-samples (``GraspSampler(oversample=…)``):
:func:`contact_gap` — each finger's nearest pad's distance to the surface, summed over fingers — with
the grasps still deeper than :data:`RANK_DEPTH` (by their surface points or their axis spheres) last.
On MultiDex and procedural *training* objects the gap separates the grasps protocol v2 passes from those
it fails better than any other cheap feature tried (docs/GENERATION.md).

Only the surface points closer than ``margin`` contribute to the first term, and on a grasp most of a
hand's points are centimetres away from the object: each step finds them with a gradient-free distance
query and differentiates through those alone — the same energy and gradient as the dense sum
(tests/test_projection.py) at a fraction of the cost (the dense backward through 2048 points a grasp
was most of the projection's time).
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from evograsp.hand import HandModel
from evograsp.hand.model import finger_groups
from evograsp.physics import penetration_mm, sphere_depth
from evograsp.pose import TRANS

#: defaults chosen on MultiDex *training* objects (bench/bench_guidance.py, docs/GENERATION.md); the reach
#: term on procedural and MultiDex training objects (bench/bench_projection.py)
PROJECT_STEPS = 30
MARGIN = 0.001  # m: aim a millimetre outside, so the hand ends at the surface, not in it
NEAR = 0.01  # m: contact candidates this close to the surface are held on it
CONTACT_WEIGHT = 0.1
REACH = 0.03  # m: a finger whose nearest pad is this close is brought onto the surface
REACH_WEIGHT = 1.0
#: m: a grasp still deeper than this after the projection ranks after every grasp that is not (protocol
#: v2 fails a hand more than 5 mm inside as generated; the output is meant to be one a hand can take)
RANK_DEPTH = 0.004
DEEP_RANK = 100.0  # added to such a grasp's key: more than any contact gap (metres summed over fingers)
TABLE_MARGIN = 0.003  # m above the table: room for the pre-grasp's back-off and the squeeze
TABLE_WEIGHT = 1.0
#: added to the rank key of a grasp whose hand is under the table: after every grasp that is not, deep or not
UNDER_TABLE_RANK = 2 * DEEP_RANK
#: the spheres' push, strong enough that the pulls no longer hold a capsule inside: chosen by DexGraspBench's
#: own penetration and success on its 5 example objects (docs/GENERATION.md, "The capsules' axis spheres")
SPHERE_WEIGHT = 10.0
LR_TRANSLATION = 5e-4  # m per Adam step (Adam's steps are about lr long)
LR_JOINTS = 5e-3  # rad per Adam step


def _finger_gaps(contact_distance: torch.Tensor, groups: list[torch.Tensor]) -> torch.Tensor:
    """(B, F) each finger's nearest pad's unsigned distance to the surface, from (B, C) signed distances."""
    d = contact_distance.abs()
    return torch.stack([d[:, g].amin(-1) for g in groups], -1)


def contact_gap(hand: HandModel, poses: torch.Tensor, distance: Callable[[torch.Tensor], torch.Tensor]) -> torch.Tensor:
    """(B,) Σ over fingers of the nearest pad's distance to the object's surface (m): 0 when every finger
    touches. No gradient."""
    with torch.no_grad():
        return _finger_gaps(distance(hand.contact_points(poses)), finger_groups(hand)).sum(-1)


def rank_key(hand: HandModel, poses: torch.Tensor, distance: Callable[[torch.Tensor], torch.Tensor]) -> torch.Tensor:
    """(B,) the over-sampling's ranking, least first: :func:`contact_gap`, after every grasp whose deepest
    surface point and deepest axis sphere are within :data:`RANK_DEPTH` for those that are not. No gradient."""
    with torch.no_grad():
        return contact_gap(hand, poses, distance) + too_deep(hand, poses, distance) * DEEP_RANK


def too_deep(hand: HandModel, poses: torch.Tensor, distance: Callable[[torch.Tensor], torch.Tensor]) -> torch.Tensor:
    """(B,) whether a grasp's deepest surface point or axis sphere is more than :data:`RANK_DEPTH` inside (every
    ranking puts those last). No gradient."""
    with torch.no_grad():
        depth = torch.maximum(penetration_mm(hand, poses, distance) * 1e-3, sphere_depth(hand, poses, distance))
        return depth > RANK_DEPTH


def projection_energy(
    hand: HandModel,
    pose: torch.Tensor,
    distance: Callable[[torch.Tensor], torch.Tensor],
    margin: float = MARGIN,
    near: float = NEAR,
    contact_weight: float = CONTACT_WEIGHT,
    reach: float = REACH,
    reach_weight: float = REACH_WEIGHT,
    groups: list[torch.Tensor] | None = None,
    sparse: bool = True,
    table: torch.Tensor | None = None,
) -> torch.Tensor:
    """The projection's energy (B,) at poses (B, 9 + joints) (module docstring). ``sparse``: the surface
    term over the points closer than ``margin`` only, found without gradient (needs a distance with
    ``select_rows`` and ``below``, as :class:`~evograsp.objects.sdf.SDFGrid` and :class:`~evograsp.objects.sdf.BoundSDF`
    have); the dense sum otherwise. Both give the same value and gradient. ``groups``: the hand's
    :func:`~evograsp.hand.model.finger_groups` (computed when not given); ``table``: (B,) plane heights."""
    frames = hand.link_frames(pose)
    if table is not None:
        z = hand.surface_points(pose, frames)[..., 2]
        under = TABLE_WEIGHT * torch.relu(table[:, None].to(z.dtype) + TABLE_MARGIN - z).pow(2).sum(-1)
        return (
            projection_energy(hand, pose, distance, margin, near, contact_weight, reach, reach_weight, groups, sparse)
            + under
        )
    contacts = hand.contact_points(pose, frames)
    dc = distance(contacts)
    centres = hand.sphere_centres(pose, frames)
    if centres.shape[1]:  # few (about 150 on the ShadowHand): dense
        energy = SPHERE_WEIGHT * torch.relu(margin + hand.sphere_radius - distance(centres)).pow(2).sum(-1)
    else:
        energy = dc.new_zeros(dc.shape[0])
    off = (dc.abs() < near).detach() * torch.relu(dc - margin)
    energy = energy + contact_weight * off.pow(2).sum(-1)
    if reach_weight:
        # the fingers close onto the object; the root does not follow them in (the translation enters
        # every point additively, so this takes the reach term's gradient off the translation only)
        t = pose[:, None, TRANS]
        fingers = distance(contacts - t + t.detach())
        gaps = _finger_gaps(fingers, finger_groups(hand) if groups is None else groups)
        energy = energy + reach_weight * ((gaps < reach).detach() * torch.relu(gaps - margin)).pow(2).sum(-1)
    # the surface term over the points off the capsules: the spheres above stand for the capsules' own
    select, below = (getattr(distance, a, None) for a in ("select_rows", "below")) if sparse else (None, None)
    if select is None or below is None:
        return energy + torch.relu(margin - distance(hand.transform(pose, hand.uncovered, frames))).pow(2).sum(-1)
    with torch.no_grad():
        close = below(hand.transform(pose, hand.uncovered, frames), margin)
    rows, cols = torch.nonzero(close, as_tuple=True)
    if len(rows) == 0:
        return energy
    points = hand.uncovered.apply_at(*frames, rows, cols)
    d = select(rows)(points[:, None])[:, 0]
    return energy.index_add(0, rows, torch.relu(margin - d).pow(2))


def project_out(
    hand: HandModel,
    poses: torch.Tensor,
    distance: Callable[[torch.Tensor], torch.Tensor],
    steps: int = PROJECT_STEPS,
    margin: float = MARGIN,
    near: float = NEAR,
    contact_weight: float = CONTACT_WEIGHT,
    reach: float = REACH,
    reach_weight: float = REACH_WEIGHT,
    table: torch.Tensor | None = None,
) -> torch.Tensor:
    """Poses (B, 9 + the hand's joints) moved out of the object by ``steps`` Adam steps (module docstring);
    ``table``: (B,) heights of a table under the object (None: none)."""
    if steps <= 0 or len(poses) == 0:
        return poses
    dtype = hand.dtype
    base = poses.detach().to(dtype)
    t = base[:, TRANS].clone().requires_grad_(True)
    q = base[:, 9:].clone().requires_grad_(True)  # the hand's joints, whichever hand
    rot = base[:, 3:9]
    opt = torch.optim.Adam([{"params": [t], "lr": LR_TRANSLATION}, {"params": [q], "lr": LR_JOINTS}])
    best = base.clone()
    best_e = torch.full((len(base),), float("inf"), dtype=dtype)
    groups = finger_groups(hand)
    with torch.enable_grad():
        for k in range(steps + 1):
            pose = torch.cat([t, rot, q], 1)
            energy = projection_energy(
                hand, pose, distance, margin, near, contact_weight, reach, reach_weight, groups, table=table
            )
            with torch.no_grad():  # each grasp keeps its best iterate: Adam's momentum can overshoot
                better = energy < best_e
                best[better] = pose[better].detach()
                best_e = torch.where(better, energy.detach(), best_e)
            if k == steps:
                break
            opt.zero_grad()
            energy.sum().backward()
            opt.step()
            with torch.no_grad():
                q.copy_(hand.clamp_joints(q))
    return best.to(poses.dtype)
