"""The projection out of the object (sampling.projection): the hand leaves the object, keeps touching it."""

from __future__ import annotations

import torch
import trimesh

from evograsp.hand import load_hand
from evograsp.objects import object_from_mesh
from evograsp.physics import penetration_mm
from evograsp.pose import make_pose
from evograsp.sampling.projection import project_out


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
    assert (deep < 2.0).all(), deep  # 8 mm deep: most of the way out in 30 steps
    assert torch.equal(out[:, 3:9], poses[:, 3:9])  # the rotation is kept
    assert (out[:, 9:] >= hand.joint_lower).all() and (out[:, 9:] <= hand.joint_upper).all()
    # it backed out, it did not fly off: the palm's contact candidates are still within 3 mm of the face
    gap = box.sdf(hand.contact_points(out)).abs().amin(-1)
    assert (gap < 0.003).all(), gap
    assert torch.equal(project_out(hand, poses, box.sdf, steps=0), poses)
