"""Protocol v2: executed like a robot (pre-grasp → approach → close → bounded squeeze), pushed by the
object's weight from one settled grasp, admissible only when the generated hand is not inside the object."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
import trimesh

from evograsp.errors import InputError
from evograsp.hand import load_hand
from evograsp.hand.model import FLEXION_JOINTS, PALM_NORMAL
from evograsp.objects import object_from_mesh
from evograsp.pose import JOINT_NAMES, make_pose, rot6d_to_matrix
from evograsp.sim import DEFAULT_PROTOCOL, PROTOCOL_V1, PROTOCOL_V2, Protocol, evaluate_object, get_protocol
from evograsp.sim.pregrasp import pregrasp


@pytest.fixture(scope="module")
def box():
    return object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.04)), "box")


def _palm_on_top(gap: float, joints: torch.Tensor | None = None) -> torch.Tensor:
    """One pose whose palm faces the box's +z face (0.02 m high), palm surface ``gap`` above it."""
    # columns: root x → +y, root y → +z, root z (the fingers) → +x, so the palm normal (root −y) points down
    rot = torch.tensor([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]], dtype=torch.float64)
    n = rot @ torch.tensor(PALM_NORMAL, dtype=torch.float64)
    assert torch.allclose(n, torch.tensor([0.0, 0, -1], dtype=torch.float64))
    palm_centre = rot @ torch.tensor([0.0, 0.0, 0.29], dtype=torch.float64)
    t = torch.tensor([0.0, 0.0, 0.02 + 0.0111 + gap], dtype=torch.float64) - palm_centre
    q = torch.zeros(1, 24, dtype=torch.float64) if joints is None else joints
    return make_pose(t[None], rot[None], q)


def test_v2_stays_frozen_and_selectable_beside_v1():
    assert DEFAULT_PROTOCOL is not PROTOCOL_V2 and get_protocol("v2") is PROTOCOL_V2
    assert get_protocol("v1") is PROTOCOL_V1 and PROTOCOL_V1.execution == "place"
    with pytest.raises(dataclasses.FrozenInstanceError):
        PROTOCOL_V2.max_penetration = 0.1  # type: ignore[misc]
    p = PROTOCOL_V2
    assert p.execution == "approach" and p.reset_per_direction and p.max_rotation and p.max_penetration
    assert p.acceleration * p.fixed_mass == pytest.approx(0.981)  # the object's own weight, 100 g under 1 g
    # the bounded grip: a blocked finger presses with squeeze_torque (target offset torque / kp), at most the limit
    assert p.squeeze_offset == pytest.approx(p.squeeze_torque / p.kp) and p.squeeze_torque <= p.force_limit
    with pytest.raises(InputError, match="execution"):
        Protocol(version="x", execution="teleport")
    with pytest.raises(InputError, match="max_penetration"):
        Protocol(version="x", max_penetration=-0.001)


def test_pregrasp_backs_off_against_the_palm_normal_and_opens_the_flexion_joints():
    hand = load_hand(dtype=torch.float64)
    q = hand.clamp_joints(torch.full((1, 24), 0.6, dtype=torch.float64))
    pose = _palm_on_top(0.0, q)
    pos, q_pre = pregrasp(hand, pose, 0.05, 1.0)
    normal = rot6d_to_matrix(pose[:, 3:9])[0] @ torch.tensor(PALM_NORMAL, dtype=torch.float64)
    assert torch.allclose(pos[0] - pose[0, :3], -0.05 * normal)  # backed off, so the hand approaches along the normal
    flex = list(FLEXION_JOINTS)
    assert torch.all(q_pre[0, flex] == 0) and len(flex) == 15
    kept = [i for i in range(24) if i not in flex]
    assert torch.equal(q_pre[0, kept], q[0, kept])  # wrist, abduction, LFJ5, THJ5, THJ3 keep the grasp's angle
    assert {JOINT_NAMES[i] for i in kept} == {"WRJ2", "WRJ1", "FFJ4", "MFJ4", "RFJ4", "LFJ5", "LFJ4", "THJ5", "THJ3"}
    _, half = pregrasp(hand, pose, 0.05, 1.0, open_max=0.2)
    assert torch.allclose(half[0, flex], q[0, flex] - q[0, flex].clamp(-0.2, 0.2))  # towards 0 by at most 0.2 rad


def test_a_free_object_fails_every_direction_as_soon_as_it_leaves(box):
    far = make_pose(torch.tensor([[0.5, 0.0, 0.0]]), torch.eye(3)[None], torch.zeros(1, 24))
    res = evaluate_object(box, far, protocol="v2", workers=1, progress=False)
    assert res.protocol is PROTOCOL_V2 and not res.suc1[0] and not res.sim_suc1[0]
    # the push stops at the first check past 2 cm: a 1 g push moves a free object 2 cm in < 0.1 s
    assert (res.displacement_mm[0] >= 20).all() and (res.displacement_mm[0] < 40).all()
    assert res.squeeze_drift_mm[0] < 1e-6 and res.approach_drift_mm[0] < 1e-6


def test_a_hand_inside_the_object_is_not_admissible_and_cannot_begin_there(box):
    """Palm 1.5 cm inside the box: inadmissible as generated, whatever the simulation makes of it; its
    pre-grasp is clear, so the approach itself shoves the object (the hand does not start inside)."""
    inside, touching = _palm_on_top(-0.015), _palm_on_top(0.008)
    res = evaluate_object(box, torch.cat([inside, touching]).float(), protocol="v2", workers=1, progress=False)
    assert res.pen_mm[0] > 10 and not res.admissible[0] and not res.suc6[0] and not res.suc1[0]
    assert res.pen_mm[1] < PROTOCOL_V2.max_penetration * 1e3 and res.admissible[1]
    assert res.pregrasp_pen_mm[0] < 1e-6  # 5 cm back, the flat hand is clear of the box
    assert res.approach_drift_mm[0] > 10  # the palm, driven to the pose, pushed the box ahead of it
    # a pre-grasp inside the object (backed off *into* it) cannot be reached from outside: not admissible
    flipped = _palm_on_top(0.0)
    rot = rot6d_to_matrix(flipped[:, 3:9])
    flip = torch.diag(torch.tensor([1.0, -1.0, -1.0], dtype=torch.float64))  # the palm faces up, away from the box
    flipped = make_pose(flipped[:, :3], rot @ flip, flipped[:, 9:])
    palm = load_hand(dtype=torch.float64).link_frames(flipped)[1][0, 2]
    # the back of the hand on the top face, the palm facing up
    flipped[:, :3] += torch.tensor([0.0, 0.0, 0.02 + 0.015], dtype=torch.float64) - palm
    res = evaluate_object(box, flipped.float(), protocol="v2", workers=1, progress=False)
    assert res.pregrasp_pen_mm[0] > PROTOCOL_V2.max_pregrasp_penetration * 1e3 and not res.admissible[0]


def test_summary_keeps_every_v1_key_and_adds_v2s(box):
    far = make_pose(torch.tensor([[0.5, 0.0, 0.0]] * 2), torch.eye(3).repeat(2, 1, 1), torch.zeros(2, 24))
    s = evaluate_object(box, far, protocol="v2", workers=1, progress=False).summary()
    for key in ("protocol", "num_grasps", "suc6", "suc1", "pen_mm", "diversity", "grasps_per_s"):
        assert key in s
    for key in (
        "suc6_ungated",
        "suc1_ungated",
        "admissible",
        "approach_drift_mm",
        "squeeze_drift_mm",
        "max_penetration_mm",
        "pen_median_mm",
    ):
        assert key in s
    assert s["protocol"] == "v2" and s["max_penetration_mm"] == pytest.approx(5.0) and s["admissible"] == 1.0
    assert np.isnan(s["diversity"])
