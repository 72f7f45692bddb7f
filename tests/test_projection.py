"""The projection out of the object (sampling.projection): the hand leaves the object, keeps touching it."""

from __future__ import annotations

import torch
import trimesh

from evograsp.hand import load_hand
from evograsp.hand.model import finger_groups
from evograsp.objects import object_from_mesh
from evograsp.objects.sdf import SDFBank
from evograsp.physics import penetration_mm, sphere_depth
from evograsp.pose import make_pose
from evograsp.sampling.projection import _finger_gaps, contact_gap, project_out, projection_energy, rank_key


def _palm_into_box(depth: float, n: int = 4) -> torch.Tensor:
    """Open hands whose palm faces the +z face of a 6 × 5 × 4 cm box, sunk ``depth`` into it."""
    rot = torch.tensor([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])  # palm normal (root −y) → −z, fingers → +x
    palm = rot @ torch.tensor([0.0, 0.0, 0.29])
    t = torch.tensor([0.0, 0.0, 0.02 + 0.0111 - depth]) - palm
    q = torch.zeros(n, 24)
    q[:, 3:6] = torch.linspace(0.0, 0.3, n)[:, None]  # the index finger a little bent, differently per grasp
    return make_pose(t.repeat(n, 1), rot.repeat(n, 1, 1), q)


def test_projection_takes_the_hand_out_of_the_object_and_keeps_it_on_the_surface():
    box = object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.04)), "box")
    hand = load_hand()
    poses = _palm_into_box(0.004)
    before = penetration_mm(hand, poses, box.sdf)
    assert (before > 3).all()
    out = project_out(hand, poses, box.sdf, steps=30)
    after = penetration_mm(hand, out, box.sdf)
    assert (after < 1.0).all(), after
    deep = penetration_mm(hand, project_out(hand, _palm_into_box(0.008), box.sdf, steps=30), box.sdf)
    assert (deep < 4.0).all(), deep  # 8 mm deep: more than half the way out in 30 steps
    assert torch.equal(out[:, 3:9], poses[:, 3:9])  # the rotation is kept
    assert (out[:, 9:] >= hand.joint_lower).all() and (out[:, 9:] <= hand.joint_upper).all()
    # it backed out, it did not fly off: a contact candidate is still within 5 mm of the face (Adam
    # overshoots the 4 mm it had to back out by; the reach term then closes the fingers, not the palm)
    gap = box.sdf(hand.contact_points(out)).abs().amin(-1)
    assert (gap < 0.005).all(), gap
    assert torch.equal(project_out(hand, poses, box.sdf, steps=0), poses)


def test_sparse_energy_equals_the_dense_sum_in_value_and_gradient():
    box = object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.04)), "box")
    hand = load_hand()
    poses = _palm_into_box(0.004)
    poses[0, 2] += 0.05  # one grasp away from the object: no point inside, an empty active set for it
    grads = []
    for sparse in (True, False):
        pose = poses.clone().requires_grad_(True)
        e = projection_energy(hand, pose, box.sdf, sparse=sparse)
        e.sum().backward()
        grads.append((e.detach(), pose.grad))
    (e_s, g_s), (e_d, g_d) = grads
    assert (e_d[1:] > 0).all() and e_d[0] == 0
    torch.testing.assert_close(e_s, e_d, rtol=1e-5, atol=1e-10)
    torch.testing.assert_close(g_s, g_d, rtol=1e-4, atol=1e-8)
    # several objects in one batch (BoundSDF.select_rows): the same as each object's grid alone
    ball = object_from_mesh(trimesh.creation.icosphere(3, 0.03), "ball")
    bound = SDFBank([box.sdf, ball.sdf]).bind(torch.tensor([0, 1, 0, 1]))
    mixed = projection_energy(hand, poses, bound)
    torch.testing.assert_close(mixed[0::2], projection_energy(hand, poses[0::2], box.sdf, sparse=False))
    torch.testing.assert_close(mixed[1::2], projection_energy(hand, poses[1::2], ball.sdf, sparse=False))


def test_reach_closes_the_fingers_onto_a_face_they_hover_over():
    # fingers over a large face, the hand 1.5 cm above it: most pads beyond those the contact term holds
    # (1 cm), all within the reach (3 cm)
    slab = trimesh.creation.box((0.14, 0.10, 0.04), transform=trimesh.transformations.translation_matrix([0.05, 0, 0]))
    face = object_from_mesh(slab, "slab")
    hand = load_hand()
    poses = _palm_into_box(-0.015)
    gaps = lambda p: _finger_gaps(face.sdf(hand.contact_points(p)), finger_groups(hand))  # noqa: E731
    assert (gaps(poses) > 0.007).all() and (gaps(poses) < 0.03).all()
    without = project_out(hand, poses, face.sdf, steps=30, reach_weight=0.0)
    assert (contact_gap(hand, without, face.sdf) > 0.03).all()
    out = project_out(hand, poses, face.sdf, steps=30)
    # every finger on the face: each finger's nearest pad within 5 mm (the thumb's capsule, not its pads,
    # is what meets the face first, and the axis spheres keep that capsule out)
    assert (gaps(out) < 0.005).all(), gaps(out)
    assert (penetration_mm(hand, out, face.sdf) < 1.5).all()
    assert (sphere_depth(hand, out, face.sdf) < 2e-4).all()  # the capsules end outside
    torch.testing.assert_close(contact_gap(hand, out, face.sdf), gaps(out).sum(-1))


def test_rank_key_puts_grasps_too_deep_after_every_other():
    box = object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.04)), "box")
    hand = load_hand()
    deep, above = _palm_into_box(0.008, n=1), _palm_into_box(-0.02, n=1)  # 9.7 mm and 0 mm inside
    poses = torch.cat([deep, above])
    gap, key = contact_gap(hand, poses, box.sdf), rank_key(hand, poses, box.sdf)
    assert gap[0] < gap[1]  # the sunk hand's pads are nearer the surface ...
    assert key[0] > key[1]  # ... but 8 mm inside it ranks last
    torch.testing.assert_close(key[1], gap[1])
