"""A hand is a parameter: the registry, the shipped LEAP and Allegro models, their kinematics against
MuJoCo's, their derived point sets, the physics terms and the judge's pre-grasp on them."""

from __future__ import annotations

import dataclasses
import pickle
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
import trimesh

import evograsp
from evograsp.errors import InputError
from evograsp.hand import HAND_NAMES, PointRules, get_hand, load_hand
from evograsp.hand.description import GENERIC_POINTS
from evograsp.hand.model import finger_groups
from evograsp.hand.registry import MENAGERIE, HandDescription
from evograsp.objects import object_from_mesh
from evograsp.physics import contact_count, penetration_mm, physics_terms, srf
from evograsp.pose import make_pose, matrix_to_quat, random_rotations, rot6d_to_matrix
from evograsp.sim.pregrasp import pregrasp

OTHER = ("leap", "allegro")


@pytest.fixture(scope="module", params=OTHER)
def other(request):
    desc = get_hand(request.param)
    model = mujoco.MjModel.from_xml_string(desc.xml())
    return desc, load_hand(dtype=torch.float64, hand=request.param), model, mujoco.MjData(model)


def random_poses(hand, n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    rot = random_rotations(n, g, dtype=hand.dtype)
    trans = torch.randn(n, 3, generator=g, dtype=hand.dtype) * 0.3
    u = torch.rand(n, hand.num_joints, generator=g, dtype=hand.dtype)
    return make_pose(trans, rot, hand.joint_lower + u * (hand.joint_upper - hand.joint_lower))


def open_pose(hand, t=(0.0, 0.0, 0.0)) -> torch.Tensor:
    q = hand.clamp_joints(torch.tensor(hand.description.open_joints, dtype=hand.dtype))
    return make_pose(torch.tensor([t], dtype=hand.dtype), torch.eye(3, dtype=hand.dtype)[None], q[None])


def test_three_hands_load_with_their_own_joint_counts():
    assert HAND_NAMES == ("shadow", "leap", "allegro")
    for name, joints in (("shadow", 24), ("leap", 16), ("allegro", 16)):
        hand = load_hand(hand=name)
        assert hand.name == name and hand.num_joints == joints and hand.pose_dim == 9 + joints
        assert len(hand.joint_names) == joints == len(hand.joint_lower) == len(hand.description.open_joints)
        assert hand.body_names[0] == hand.description.root_body
        assert hand.surface_points(torch.zeros(2, hand.pose_dim) + open_pose(hand).float()).shape == (2, 2048, 3)
        assert hand.fingertips(open_pose(hand).float()).shape == (1, len(hand.description.fingertip_bodies), 3)
    shadow, named = load_hand(), load_hand(hand="shadow")  # the default is the ShadowHand, as before
    assert shadow.name == "shadow" and shadow.description is get_hand("shadow")
    assert torch.equal(shadow.surface.local, named.surface.local) and shadow.body_names == named.body_names


def test_shipped_files_carry_licence_and_provenance():
    readme = (MENAGERIE / "README.md").read_text()
    assert "MuJoCo Menagerie" in readme and "MIT" in readme and "BSD-2-Clause" in readme
    for folder in ("leap_hand", "wonik_allegro"):
        assert (MENAGERIE / folder / "LICENSE").is_file() and (MENAGERIE / folder / "right_hand.xml").is_file()
    assert (MENAGERIE / "leap_hand" / "assets" / "tip.obj").is_file()
    assert MENAGERIE.is_relative_to(Path(evograsp.__file__).parent)  # inside the package: shipped in the wheel


def test_simulation_mjcf_is_a_mocap_hand_without_actuators(other):
    desc, hand, model, _ = other
    assert model.nmocap == 1 and model.body(desc.root_body).mocapid[0] == 0
    assert model.nu == 0 and model.nsensor == 0  # the judge adds its own servos
    assert [model.joint(j).name for j in range(model.njnt)] == list(desc.mjcf_joint_names)
    assert len(hand.body_names) == model.nbody - 1


def test_fk_matches_mujoco(other):
    """Random root poses (as mocap) and joints within limits: every body frame equals mj_kinematics."""
    _, hand, model, data = other
    poses = random_poses(hand, 32, seed=3)
    rot, pos = hand.link_frames(poses)
    quat = matrix_to_quat(rot[:, 0])
    ids = [model.body(n).id for n in hand.body_names]
    worst_pos = worst_rot = 0.0
    for b in range(len(poses)):
        data.mocap_pos[0] = poses[b, :3].numpy()
        data.mocap_quat[0] = quat[b].numpy()
        data.qpos[:] = poses[b, 9:].numpy()
        mujoco.mj_kinematics(model, data)
        worst_pos = max(worst_pos, np.abs(data.xpos[ids] - pos[b].numpy()).max())
        worst_rot = max(worst_rot, np.abs(data.xmat[ids].reshape(-1, 3, 3) - rot[b].numpy()).max())
    assert worst_pos < 1e-5 and worst_rot < 1e-5, (worst_pos, worst_rot)


def test_joint_limits_are_the_mjcf_ranges(other):
    desc, hand, model, _ = other
    rng = np.array([model.jnt_range[model.joint(n).id] for n in desc.mjcf_joint_names])
    assert np.allclose(hand.joint_lower.numpy(), rng[:, 0]) and np.allclose(hand.joint_upper.numpy(), rng[:, 1])


@pytest.mark.parametrize("name", HAND_NAMES)
def test_closing_the_flexion_joints_curls_the_fingers_along_the_palm_normal(name):
    """The description's palm normal and closing signs agree with the MJCF: closing every flexion joint by
    0.5 rad from the open hand moves each non-thumb fingertip at least 1 cm along the palm normal."""
    hand = load_hand(dtype=torch.float64, hand=name)
    desc = hand.description
    start = open_pose(hand)
    closed = start.clone()
    for i, s in zip(desc.flexion_joints, desc.closing_sign):
        closed[0, 9 + i] += 0.5 * s
    closed[:, 9:] = hand.clamp_joints(closed[:, 9:])
    move = hand.fingertips(closed)[0] - hand.fingertips(start)[0]
    along = move @ torch.tensor(desc.palm_normal, dtype=torch.float64)
    fingers = [k for k, b in enumerate(desc.fingertip_bodies) if not b.split(":")[-1].startswith("th")]
    assert (along[fingers] > 0.01).all(), along


def _distance_to_surface(geom, local: np.ndarray) -> np.ndarray:
    x = (local - geom.pos) @ geom.rot
    if geom.type == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
        r, h = geom.size[0], geom.size[1]
        axis_pt = np.stack([0 * x[:, 0], 0 * x[:, 0], np.clip(x[:, 2], -h, h)], 1)
        return np.abs(np.linalg.norm(x - axis_pt, axis=1) - r)
    if geom.type == int(mujoco.mjtGeom.mjGEOM_BOX):
        q = np.abs(x) - geom.size
        return np.abs(np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(1), 0))
    hull = trimesh.Trimesh(geom.vertices, geom.faces).convex_hull  # inside or on a convex hull: exact
    return np.abs((x @ hull.face_normals.T - (hull.face_normals * hull.triangles[:, 0]).sum(1)).max(1))


@pytest.mark.parametrize("name", OTHER)
def test_derived_point_sets_lie_on_the_collision_geometry(name):
    hand = load_hand(dtype=torch.float64, hand=name)
    for points in (hand.surface, hand.contacts):
        body, local = points.body.numpy(), points.local.numpy()
        dist = np.full(len(body), np.inf)
        for g in hand.geoms:
            sel = body == g.body
            if sel.any():
                dist[sel] = np.minimum(dist[sel], _distance_to_surface(g, local[sel]))
        assert dist.max() < 1e-6, dist.max()
    # every finger link a flexion joint moves has palmar candidates, and the palm has its own
    assert (hand.contacts.body == 0).sum() == 16 and len(set(hand.contacts.body.tolist())) >= 12


@pytest.mark.parametrize("name", OTHER)
def test_contact_candidates_face_the_inside_of_a_closing_hand(name):
    """Palmar candidates are the side that meets an object: with the fingers half closed, on most finger
    links (¾ at least: a thumb's base can sit beside the palm) the candidates are on average nearer the
    inside of the hand (the centroid of the fingertips and the palm's candidates) than the link's surface."""
    hand = load_hand(dtype=torch.float64, hand=name)
    desc = hand.description
    pose = open_pose(hand)
    for i, sign in zip(desc.flexion_joints, desc.closing_sign):
        pose[0, 9 + i] += 0.6 * sign
    pose[:, 9:] = hand.clamp_joints(pose[:, 9:])
    frames = hand.link_frames(pose)
    cand = hand.contact_points(pose, frames)[0]
    surf = hand.surface_points(pose, frames)[0]
    inside = torch.cat([hand.fingertips(pose, frames)[0], cand[hand.contacts.body == 0]]).mean(0)
    links = sorted(set(hand.contacts.body.tolist()) - {0})
    nearer = [
        float((cand[hand.contacts.body == b] - inside).norm(dim=1).mean())
        < float((surf[hand.surface.body == b] - inside).norm(dim=1).mean())
        for b in links
    ]
    assert np.mean(nearer) >= 0.75, dict(zip([hand.body_names[b] for b in links], nearer))


@pytest.mark.parametrize("name", OTHER)
def test_self_penetration_is_zero_open_and_positive_when_fingers_cross(name):
    hand = load_hand(dtype=torch.float64, hand=name)
    pose = open_pose(hand)
    assert float(srf(hand, pose)[0]) == 0.0
    # half-close the hand, then spread the first two fingers into each other (each finger's spread joint
    # is the one that is not flexion)
    desc = hand.description
    for i, sign in zip(desc.flexion_joints, desc.closing_sign):
        pose[0, 9 + i] += 0.8 * sign
    spread = [i for i in range(8) if i not in desc.flexion_joints]
    a, b = spread[0], spread[1]
    worst = 0.0
    for sa, sb in ((1, -1), (-1, 1)):
        p = pose.clone()
        p[0, 9 + a], p[0, 9 + b] = sa * 10.0, sb * 10.0
        p[:, 9:] = hand.clamp_joints(p[:, 9:])
        worst = max(worst, float(srf(hand, p)[0]))
    assert worst > 0.0


def test_physics_terms_run_on_leap():
    hand = load_hand(hand="leap")
    obj = object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.08)), "box_6x5x8")
    far = open_pose(hand, (0.5, 0.0, 0.0)).float()
    inside = open_pose(hand).float()  # the palm's origin at the box's centre: deep inside
    poses = torch.cat([far, inside]).requires_grad_(True)
    terms = physics_terms(hand, poses, obj.sdf)
    assert terms.spf.shape == (2,) and terms.erf[0] == 0 and terms.erf[1] > 0.01
    terms.total().sum().backward()
    assert torch.isfinite(poses.grad).all() and poses.grad[1].abs().sum() > 0
    pen = penetration_mm(hand, poses.detach(), obj.sdf)
    assert pen[0] == 0 and pen[1] > 10
    assert contact_count(hand, poses.detach(), obj.sdf)[0] == 0


def test_pregrasp_of_leap_backs_off_along_its_palm_normal_and_opens_its_flexion_joints():
    hand = load_hand(dtype=torch.float64, hand="leap")
    desc = hand.description
    poses = random_poses(hand, 4, seed=5)
    pos, q = pregrasp(hand, poses, 0.05, 1.0)
    rot = rot6d_to_matrix(poses[:, 3:9])
    back = ((poses[:, :3] - pos)[:, None] @ rot)[:, 0]  # in the root frame
    assert torch.allclose(back, 0.05 * torch.tensor(desc.palm_normal, dtype=torch.float64).expand(4, 3), atol=1e-12)
    flex = list(desc.flexion_joints)
    assert torch.allclose(q[:, flex], hand.clamp_joints(torch.zeros(4, 16, dtype=torch.float64))[:, flex])
    other = [i for i in range(16) if i not in flex]
    assert torch.equal(q[:, other], poses[:, 9:][:, other])


def test_registry_refuses_unknown_hands_and_bad_descriptions():
    with pytest.raises(InputError, match="unknown hand"):
        get_hand("robotiq")
    with pytest.raises(InputError, match="unknown hand"):
        load_hand(hand="robotiq")
    leap = get_hand("leap")
    with pytest.raises(InputError, match="unit vector"):
        HandDescription(**{**leap.__dict__, "palm_normal": (0.0, 0.0, 2.0)})
    with pytest.raises(InputError, match="closing sign"):
        HandDescription(**{**leap.__dict__, "closing_sign": (1.0,)})
    assert pickle.loads(pickle.dumps(leap)) is leap  # crosses to worker processes by name


def test_judge_refuses_poses_of_another_hand():
    from evograsp.sim import evaluate_object

    obj = object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.08)), "box_6x5x8")
    with pytest.raises(InputError, match=r"\(N, 25\)"):
        evaluate_object(obj, torch.zeros(2, 33), hand="leap", workers=1, progress=False)


def test_a_grasp_set_carries_its_hand(tmp_path):
    from evograsp.data.format import GraspSet, ObjectRef

    hand = load_hand(hand="leap")
    poses = random_poses(hand.to(torch.float64), 3, seed=7).float()
    gs = GraspSet(poses, torch.zeros(3), [ObjectRef("box", "")], hand="leap")
    back = GraspSet.load(gs.save(tmp_path / "leap.safetensors"))
    assert back.hand == "leap" and torch.equal(back.poses, gs.poses) and back.subset([0, 2]).hand == "leap"
    with pytest.raises(InputError, match=r"\(N, 33\)"):
        GraspSet(poses, torch.zeros(3), [ObjectRef("box", "")])  # 25 numbers are not a ShadowHand pose
    from evograsp.sim import evaluate_set

    with pytest.raises(InputError, match="leap hand, not the shadow hand"):
        evaluate_set(gs, hand="shadow", workers=1, progress=False)


class _FingertipPads(PointRules):
    """A hand's own rules override what differs from the generic ones: here, contacts on the fingertips only."""

    def point_sets(self, desc, model, tree, n_surface, seed):
        sets = super().point_sets(desc, model, tree, n_surface, seed)
        tips = [tree.body_names.index(b) for b in desc.fingertip_bodies]
        body, local = sets.contacts
        keep = np.isin(body, tips)
        return dataclasses.replace(sets, contacts=(body[keep], local[keep]))


def test_a_new_hand_is_one_description():
    """docs/ARCHITECTURE.md's worked example: a hand is added by writing its description. load_hand builds it
    the one way it builds every hand, by the generic point rules unless the description names its own."""
    leap = get_hand("leap")
    assert leap.point_rules is GENERIC_POINTS and get_hand("allegro").point_rules is GENERIC_POINTS
    mine = dataclasses.replace(leap, name="my_leap")  # an unregistered description is used as given
    a, b = load_hand(512, hand=mine), load_hand(512, hand="leap")
    assert a.name == "my_leap" and a.description is mine and a is load_hand(512, hand=mine)
    for s in ("surface", "contacts", "keypoints"):
        assert torch.equal(getattr(a, s).local, getattr(b, s).local)
    assert torch.equal(a.keypoint_pairs, b.keypoint_pairs)
    pads = load_hand(512, hand=dataclasses.replace(leap, name="leap_pads", point_rules=_FingertipPads()))
    tips = {pads.body_names.index(t) for t in leap.fingertip_bodies}
    assert set(pads.contacts.body.tolist()) == tips and len(pads.contacts) == 4 * 8
    assert [len(g) for g in finger_groups(pads)] == [8] * 4  # one group a finger, from the rules' fingers
    with pytest.raises(InputError, match="point_rules"):
        dataclasses.replace(leap, name="bad", point_rules=object())
