"""The optimizer proposer (synth/optimizer.py): random starts, energies, determinism, and the issue's proof
that the optimizer and the judge make and verify grasps for a hand with no dataset (LEAP)."""

from __future__ import annotations

import math

import pytest
import torch
import trimesh

from evograsp.errors import InputError
from evograsp.hand import load_hand
from evograsp.objects import object_from_mesh
from evograsp.pose import make_pose, rot6d_to_matrix
from evograsp.sim import evaluate_object
from evograsp.synth import optimizer as opt
from evograsp.synth.optimizer import ENERGIES, EnergyWeights, optimize_grasps


@pytest.fixture(autouse=True)
def one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)  # deterministic reductions, and the CI core budget
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def leap():
    return load_hand(hand="leap")


def box():
    return object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.08)), "box_6x5x8")


def sphere():
    return object_from_mesh(trimesh.creation.icosphere(subdivisions=3, radius=0.035), "sphere_r35")


def cylinder():
    return object_from_mesh(trimesh.creation.cylinder(radius=0.03, height=0.10, sections=48), "cylinder_r30_h100")


def test_shapes_keys_limits_and_determinism(leap):
    obj = box()
    poses, e = optimize_grasps(leap, obj, 6, seed=3, steps=10)
    assert poses.shape == (6, leap.pose_dim) and set(e) == set(ENERGIES) | {"total"}
    assert all(v.shape == (6,) and torch.isfinite(v).all() for v in e.values())
    q = poses[:, 9:]
    assert (q >= leap.joint_lower).all() and (q <= leap.joint_upper).all()
    again, e2 = optimize_grasps(leap, obj, 6, seed=3, steps=10)
    assert torch.equal(poses, again) and all(torch.equal(e[k], e2[k]) for k in e)
    other, _ = optimize_grasps(leap, obj, 6, seed=4, steps=10)
    assert not torch.allclose(poses, other)


def test_starts_face_the_object_from_outside(leap):
    """Each start's grasp centre (the open hand's mean contact candidate) is START_DISTANCE off the surface
    and its palm normal points at the object within the approach cone."""
    obj = box()
    starts = opt.random_starts(leap, obj, 64, torch.Generator().manual_seed(0))
    rot = rot6d_to_matrix(starts[:, 3:9])
    q_open = leap.clamp_joints(torch.tensor(leap.description.open_joints))
    centre_root = leap.contact_points(make_pose(torch.zeros(1, 3), torch.eye(3)[None], q_open[None]))[0].mean(0)
    centre = starts[:, :3] + rot @ centre_root
    d = obj.sdf(centre)
    lo, hi = opt.START_DISTANCE
    assert (d > lo - 0.002).all() and (d < hi + 0.002).all(), d
    palm = rot @ torch.tensor(leap.description.palm_normal)
    step = 1e-3 * torch.eye(3)
    grad = torch.stack([obj.sdf(centre + step[k]) - obj.sdf(centre - step[k]) for k in range(3)], -1)
    facing = (palm * -torch.nn.functional.normalize(grad, dim=-1)).sum(-1)
    assert (facing > math.cos(opt.APPROACH_CONE) - 0.02).all(), facing


def test_descent_lowers_the_energy(leap):
    obj = box()
    _, start = optimize_grasps(leap, obj, 16, seed=0, steps=0)
    _, end = optimize_grasps(leap, obj, 16, seed=0, steps=80)
    assert end["total"].median() < 0.5 * start["total"].median()
    assert end["contact"].median() < start["contact"].median()


def test_sparse_depth_in_hand_equals_the_dense_sum(leap):
    """The bounding-sphere prefilter loses nothing: the same sum over every (grasp, geom, point)."""
    obj = box()
    poses = opt.random_starts(leap, obj, 8, torch.Generator().manual_seed(1))
    poses[:, :3] -= 0.03 * torch.nn.functional.normalize(poses[:, :3], dim=-1)  # push the hands into the box
    frames = leap.link_frames(poses)
    points = obj.points[:200]
    solids = opt._solids(leap)
    sparse = opt._depth_in_hand(solids, frames, points)
    brot, bpos = frames
    dense = torch.zeros(8)
    for body, pos, rot, _, nrm, off in solids.planes:
        for g in range(len(body)):
            r = brot[:, body[g]] @ rot[g]
            c = bpos[:, body[g]] + (brot[:, body[g]] @ pos[g])
            local = (points[None] - c[:, None]) @ r  # (B, P, 3)
            dense += torch.relu(-(local @ nrm[g].T - off[g]).amax(-1)).sum(-1)
    assert solids.capsules is None  # LEAP: boxes and two convex tip meshes
    assert dense.sum() > 0.01 and torch.allclose(sparse, dense, atol=1e-5), (sparse, dense)


def test_weights_are_validated():
    with pytest.raises(InputError, match="contact"):
        EnergyWeights(contact=-1.0)
    with pytest.raises(InputError, match="num"):
        optimize_grasps(load_hand(hand="leap"), box(), 0)


def _verify(hand_name: str, obj, num: int, seed: int = 0):
    hand = load_hand(hand=hand_name)
    poses, _ = optimize_grasps(hand, obj, num, seed=seed, steps=200)
    # protocol v2: the optimizer's proposals are calibrated against it (v3's constants are the ShadowHand's
    # of DexGraspBench; the other hands' v3 calibration belongs to the hands issue)
    res = evaluate_object(obj, poses, "v2", workers=1, progress=False, hand=hand_name)
    # the same hands, 10 cm back along their approach (against the palm normal): nothing within reach
    palm = rot6d_to_matrix(poses[:, 3:9]) @ torch.tensor(hand.description.palm_normal)
    far = poses.clone()
    far[:, :3] -= 0.10 * palm
    away = evaluate_object(obj, far, "v2", workers=1, progress=False, hand=hand_name)
    return res, away


@pytest.mark.slow
@pytest.mark.parametrize("make", [box, sphere, cylinder], ids=["box", "sphere", "cylinder"])
def test_optimizer_and_judge_make_and_verify_leap_grasps(make):
    """The issue's proof of the hand abstraction: for the LEAP hand, with no dataset, the optimizer
    proposes grasps and the judge (protocol v2) verifies some of them; moved away, none holds.
    Measured (seed 0, 24 grasps, docs/HANDS.md): Suc.6 box 0.75, sphere 0.25, cylinder 0.54."""
    res, away = _verify("leap", make(), 24)
    assert res.protocol.version == "v2" and res.joints.shape == (24, 16)
    assert res.suc6.sum() >= 1 and (res.suc6 <= res.admissible).all()
    assert not away.suc6.any()


@pytest.mark.slow
def test_optimizer_grasps_for_the_shadowhand_pass_the_judge():
    """The same proposer on the default hand (measured Suc.6 on the box, seed 0, 16 grasps: 0.75, docs/HANDS.md)."""
    res, away = _verify("shadow", box(), 16)
    assert res.joints.shape == (16, 24) and res.suc6.sum() >= 1
    assert not away.suc6.any()
