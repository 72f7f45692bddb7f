"""Physics terms: gradients (gradcheck in float64), what each term measures, the fast paths' equivalence."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from evograsp.hand import load_hand
from evograsp.objects.sdf import SDFBank, SDFGrid
from evograsp.physics import contact_count, erf, penetration_mm, physics_terms, spf, sphere_depth, srf
from evograsp.pose import JOINT_NAMES, make_pose, random_rotations

RADIUS = 0.04


@pytest.fixture(scope="module")
def hand():
    return load_hand(dtype=torch.float64)


@pytest.fixture(scope="module")
def ball():
    """A 4 cm ball at the origin: its grid in float64, and the analytic distance to compare with."""
    return SDFGrid.from_mesh(trimesh.creation.icosphere(3, RADIUS), voxel=0.003).to(torch.float64)


def exact_ball(points: torch.Tensor) -> torch.Tensor:
    return points.norm(dim=-1) - RADIUS


def joints(**angles) -> torch.Tensor:
    q = torch.zeros(24, dtype=torch.float64)
    for name, v in angles.items():
        q[JOINT_NAMES.index(name)] = v
    return q


def pose_with(hand, body: str, at, q: torch.Tensor, rot=None) -> torch.Tensor:
    """A pose (1, 33) whose ``body`` origin is at ``at`` (object frame)."""
    rot = torch.eye(3, dtype=torch.float64) if rot is None else rot
    p0 = make_pose(torch.zeros(1, 3, dtype=torch.float64), rot[None], q[None])
    _, pos = hand.link_frames(p0)
    origin = pos[0, hand.body_names.index(body)]
    return make_pose(torch.as_tensor(at, dtype=torch.float64)[None] - origin, rot[None], q[None])


@pytest.fixture(scope="module")
def grasping(hand):
    """Two poses with fingers at and inside the ball's surface, index and middle fingers crossed.

    Generic rotations and offsets keep hand points off the grid's cell faces, where trilinear
    interpolation has a kink that central differences would straddle."""
    rot = random_rotations(2, torch.Generator().manual_seed(3), dtype=torch.float64)
    curled = joints(FFJ4=-0.3, MFJ4=0.3, FFJ3=0.6, FFJ2=0.5, MFJ3=0.5, THJ5=0.8, THJ4=1.0)
    a = pose_with(hand, "robot0:ffdistal", (0.0013, -0.0071, RADIUS - 0.0043), curled, rot[0])
    b = pose_with(hand, "robot0:palm", (0.0021, 0.0017, -RADIUS - 0.0123), joints(FFJ2=0.3, RFJ3=0.4), rot[1])
    return torch.cat([a, b])


# --- gradients --------------------------------------------------------------------------------------


def test_gradcheck_forward_kinematics(hand, grasping):
    pose = grasping.clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda p: hand.keypoint_positions(p), (pose,), eps=1e-6, atol=1e-6)


def test_gradcheck_sdf_grid(ball):
    g = torch.Generator().manual_seed(0)
    pts = (torch.randn(20, 3, generator=g, dtype=torch.float64) * 0.03).requires_grad_(True)
    far = torch.tensor([[0.3, 0.0123, 0.0517]], dtype=torch.float64, requires_grad=True)  # outside the grid
    assert torch.autograd.gradcheck(ball, (pts,), eps=1e-7, atol=1e-6)
    assert torch.autograd.gradcheck(ball, (far,), eps=1e-7, atol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("term", ["spf", "erf", "srf"])
def test_gradcheck_terms(hand, ball, grasping, term):
    fn = {
        "spf": lambda p: spf(hand, p, ball),
        "erf": lambda p: erf(hand, p, ball),
        "srf": lambda p: srf(hand, p),
    }[term]
    pose = grasping.clone().requires_grad_(True)
    assert (fn(pose) > 0).any(), "the poses must exercise the term"
    assert torch.autograd.gradcheck(fn, (pose,), eps=1e-7, atol=1e-5, rtol=1e-3)


# --- what each term measures ------------------------------------------------------------------------


def test_far_away_hand_feels_nothing(hand, ball, grasping):
    far = grasping.clone()
    far[:, :3] += torch.tensor([0.6, 0.0, 0.0], dtype=torch.float64)
    far.requires_grad_(True)
    t = physics_terms(hand, far, ball)
    assert torch.equal(t.spf, torch.zeros(2, dtype=torch.float64)) and torch.equal(t.erf, t.spf)
    (t.spf.sum() + t.erf.sum()).backward()
    assert torch.equal(far.grad, torch.zeros_like(far))
    assert (contact_count(hand, far.detach(), ball) == 0).all()


def test_spf_pulls_nearby_pads_onto_the_surface(hand, ball, grasping):
    near = grasping[:1].clone().requires_grad_(True)
    value = spf(hand, near, ball)
    assert value.item() > 0
    value.sum().backward()
    step = near.detach() - 1e-3 * near.grad / near.grad.norm()
    assert spf(hand, step, ball).item() < value.item()


def test_erf_is_the_depth_of_the_deepest_point(hand, ball):
    """A straight index finger pushed up into the ball from below, its tip 6 mm deep: ERF equals the
    analytic depth of the deepest surface point (a sampled point a little short of the tip); 10 cm
    away it is 0."""
    tip = 0.026 + 0.00705  # the distal capsule's end beyond the distal body origin
    inside = pose_with(hand, "robot0:ffdistal", (0.0, 0.0, -RADIUS + 0.006 - tip), joints())
    e = erf(hand, inside, ball)
    depth_exact = torch.relu(-exact_ball(hand.surface_points(inside))).amax(-1)
    assert 0.002 < e.item() < 0.0065 and e.item() == pytest.approx(depth_exact.item(), abs=2e-4)
    assert penetration_mm(hand, inside, ball).item() == pytest.approx(1000 * e.item())
    outside = inside.clone()
    outside[0, 2] -= 0.1
    assert erf(hand, outside, ball).item() == 0.0


def test_srf_is_positive_when_fingers_cross(hand):
    zero = make_pose(torch.zeros(1, 3, dtype=torch.float64), torch.eye(3, dtype=torch.float64)[None], joints()[None])
    crossed = make_pose(
        torch.zeros(1, 3, dtype=torch.float64),
        torch.eye(3, dtype=torch.float64)[None],
        joints(FFJ4=-0.349, MFJ4=0.349)[None],
    )
    assert srf(hand, zero).item() == 0.0
    assert srf(hand, crossed).item() > 0.02


def test_contact_count_and_terms_agree(hand, ball, grasping):
    t = physics_terms(hand, grasping, ball)
    assert torch.allclose(t.spf, spf(hand, grasping, ball)) and torch.allclose(t.erf, erf(hand, grasping, ball))
    assert torch.allclose(t.srf, srf(hand, grasping))
    assert torch.allclose(t.total(2.0, 3.0, 0.5), 2 * t.spf + 3 * t.erf + 0.5 * t.srf)
    assert contact_count(hand, grasping[:1], ball).item() >= 3


# --- the fast paths change nothing --------------------------------------------------------------------


def _value_and_grad(fn, pose):
    p = pose.clone().requires_grad_(True)
    v = fn(p)
    v.sum().backward()
    return v.detach(), p.grad


def test_erf_fast_path_equals_the_plain_max(hand, ball):
    """ERF's deepest-point shortcut (SDFGrid.deepest) against the textbook max over all points."""
    g = torch.Generator().manual_seed(5)
    rot = random_rotations(64, g, dtype=torch.float64)
    poses = make_pose(
        torch.randn(64, 3, generator=g, dtype=torch.float64) * 0.06,
        rot,
        hand.joint_lower + torch.rand(64, 24, generator=g, dtype=torch.float64) * (hand.joint_upper - hand.joint_lower),
    )
    fast, g_fast = _value_and_grad(lambda p: erf(hand, p, ball), poses)
    plain, g_plain = _value_and_grad(lambda p: torch.relu(-ball(hand.surface_points(p))).amax(-1), poses)
    assert (plain > 0).sum() > 10 and (plain == 0).sum() > 0
    assert torch.allclose(fast, plain, atol=1e-12) and torch.allclose(g_fast, g_plain, atol=1e-9)


def test_sdf_bank_groups_by_object(hand):
    grids = [
        SDFGrid.from_mesh(trimesh.creation.box(s), voxel=0.005).to(torch.float64)
        for s in [(0.05, 0.05, 0.05), (0.08, 0.03, 0.04), (0.03, 0.03, 0.1)]
    ]
    g = torch.Generator().manual_seed(2)
    index = torch.tensor([2, 0, 1, 0, 2, 2, 1])
    points = torch.randn(7, 50, 3, generator=g, dtype=torch.float64) * 0.04
    bound = SDFBank(grids).bind(index)
    expected = torch.stack([grids[k](points[i]) for i, k in enumerate(index.tolist())])
    assert torch.allclose(bound(points), expected, atol=1e-12)
    deepest = bound.deepest(points)
    best = expected.min(-1).values
    assert torch.allclose(expected.gather(1, deepest[:, None])[:, 0].clamp(max=0), best.clamp(max=0))
    poses = make_pose(
        points[:, 0], random_rotations(7, g, dtype=torch.float64), torch.zeros(7, 24, dtype=torch.float64)
    )
    per_grasp = torch.stack([erf(hand, poses[i : i + 1], grids[k])[0] for i, k in enumerate(index.tolist())])
    assert torch.allclose(erf(hand, poses, bound), per_grasp, atol=1e-12)


def _lowest_capsule_point(hand, pose: torch.Tensor) -> torch.Tensor:
    """(B,) the lowest z over the hand's capsules, exactly: a capsule's lowest point is an end of its axis,
    one radius down."""
    from evograsp.hand.geometry import CAPSULE

    rot, pos = hand.link_frames(pose)
    lowest = torch.full((len(pose),), float("inf"), dtype=pose.dtype)
    for g in hand.geoms:
        if g.type != CAPSULE:
            continue
        r, h = float(g.size[0]), float(g.size[1])
        ends = torch.as_tensor(g.to_body(np.array([[0, 0, -h], [0, 0, h]])), dtype=pose.dtype)
        world = ends @ rot[:, g.body].transpose(-1, -2) + pos[:, g.body, None]
        lowest = torch.minimum(lowest, world[..., 2].amin(-1) - r)
    return lowest


def test_sphere_depth_is_the_capsules_exact_depth(hand):
    # a slab far wider than the hand, its top face at z = 0: every capsule that dips in meets that face;
    # random hands, each lowered until its deepest capsule is 0.5 to 6 mm under the face
    slab = trimesh.creation.box((0.8, 0.8, 0.1), transform=trimesh.transformations.translation_matrix([0, 0, -0.05]))
    sdf = SDFGrid.from_mesh(slab, voxel=0.004)
    g = torch.Generator().manual_seed(0)
    n = 32
    rot = random_rotations(n, g, dtype=torch.float64)
    q = hand.clamp_joints(torch.rand(n, hand.num_joints, generator=g, dtype=torch.float64))
    pose = make_pose(torch.zeros(n, 3, dtype=torch.float64), rot, q)
    target = torch.linspace(0.0005, 0.006, n, dtype=torch.float64)
    pose[:, 2] -= _lowest_capsule_point(hand, pose) + target
    exact = -_lowest_capsule_point(hand, pose)
    torch.testing.assert_close(exact, target)
    # the spheres' shortfall between centres is at most spacing² / (8 r): under 0.3 mm on these capsules
    got = sphere_depth(hand, pose, sdf)
    assert ((exact - got) >= -1e-4).all() and ((exact - got) < 3e-4).all(), (exact - got).abs().max()
