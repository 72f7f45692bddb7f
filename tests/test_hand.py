"""The canonical hand: FK against MuJoCo's own kinematics, joint limits, the link-fixed point sets (its own
rules, :mod:`evograsp.hand.shadow.points`), its description."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from evograsp.hand import MJCF_JOINT_NAMES, build_hand, get_hand, load_hand
from evograsp.hand.assets import ROOT_BODY, canonical_hand_xml
from evograsp.hand.geometry import BOX, CAPSULE, MESH
from evograsp.hand.model import finger_groups
from evograsp.hand.shadow.points import FINGERS, ShadowPointRules, finger_of
from evograsp.pose import JOINT_NAMES, make_pose, matrix_to_quat, random_rotations


@pytest.fixture(scope="module")
def hand64():
    return load_hand(dtype=torch.float64)


@pytest.fixture(scope="module")
def mj():
    model = mujoco.MjModel.from_xml_string(canonical_hand_xml(visual_meshes=False))
    return model, mujoco.MjData(model)


def random_poses(hand, n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    rot = random_rotations(n, g, dtype=hand.dtype)
    trans = torch.randn(n, 3, generator=g, dtype=hand.dtype) * 0.3
    u = torch.rand(n, len(JOINT_NAMES), generator=g, dtype=hand.dtype)
    return make_pose(trans, rot, hand.joint_lower + u * (hand.joint_upper - hand.joint_lower))


def test_model_structure(mj, hand64):
    model, _ = mj
    assert model.nmocap == 1 and model.body(ROOT_BODY).mocapid[0] == 0
    assert model.nu == 0 and model.ntendon == 0 and model.nsensor == 0  # OpenAI couplings stripped
    assert [model.joint(j).name for j in range(model.njnt)] == list(MJCF_JOINT_NAMES)
    assert hand64.body_names[0] == ROOT_BODY and len(hand64.body_names) == model.nbody - 1
    for g in range(model.ngeom):  # collision geoms collide with the world, never with each other
        name = model.geom(g).name
        if name.startswith("robot0:C_"):
            assert (model.geom_contype[g], model.geom_conaffinity[g]) == (1, 0), name


def test_visual_model_loads_and_is_inert():
    model = mujoco.MjModel.from_xml_string(canonical_hand_xml(visual_meshes=True))
    visual = [g for g in range(model.ngeom) if model.geom(g).name.startswith("robot0:V_")]
    assert visual, "the visual model has the STL geoms"
    assert all(model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0 for g in visual)


def test_fk_matches_mujoco(mj, hand64):
    """Random root poses (as mocap) and joints within limits: every body frame equals mj_kinematics."""
    model, data = mj
    poses = random_poses(hand64, 64, seed=1)
    rot, pos = hand64.link_frames(poses)
    quat = matrix_to_quat(rot[:, 0])
    ids = [model.body(n).id for n in hand64.body_names]
    worst_pos = worst_rot = 0.0
    for b in range(len(poses)):
        data.mocap_pos[0] = poses[b, :3].numpy()
        data.mocap_quat[0] = quat[b].numpy()
        data.qpos[:] = poses[b, 9:].numpy()  # canonical joint i is MuJoCo joint i
        mujoco.mj_kinematics(model, data)
        worst_pos = max(worst_pos, np.abs(data.xpos[ids] - pos[b].numpy()).max())
        worst_rot = max(worst_rot, np.abs(data.xmat[ids].reshape(-1, 3, 3) - rot[b].numpy()).max())
    assert worst_pos < 1e-5 and worst_rot < 1e-5, (worst_pos, worst_rot)


def test_fk_float32_close_to_float64(hand64):
    hand32 = load_hand()
    poses = random_poses(hand64, 16, seed=2)
    _, p64 = hand64.link_frames(poses)
    _, p32 = hand32.link_frames(poses.float())
    assert (p64 - p32.double()).abs().max() < 1e-5


def test_joint_limits_are_the_mjcf_ranges(mj, hand64):
    model, _ = mj
    rng = np.array([model.jnt_range[model.joint(n).id] for n in MJCF_JOINT_NAMES])
    assert np.allclose(hand64.joint_lower.numpy(), rng[:, 0]) and np.allclose(hand64.joint_upper.numpy(), rng[:, 1])
    assert (hand64.joint_lower < hand64.joint_upper).all()
    q = torch.stack([hand64.joint_lower - 1, hand64.joint_upper + 1, (hand64.joint_lower + hand64.joint_upper) / 2])
    c = hand64.clamp_joints(q)
    assert torch.equal(c[0], hand64.joint_lower) and torch.equal(c[1], hand64.joint_upper) and torch.equal(c[2], q[2])


def _distance_to_geom_surface(geom, local: np.ndarray) -> np.ndarray:
    """Unsigned distance of body-frame points (N, 3) to a capsule's or box's surface."""
    x = (local - geom.pos) @ geom.rot  # into the geom frame
    if geom.type == CAPSULE:
        r, h = geom.size[0], geom.size[1]
        axis_pt = np.stack([0 * x[:, 0], 0 * x[:, 0], np.clip(x[:, 2], -h, h)], 1)
        return np.abs(np.linalg.norm(x - axis_pt, axis=1) - r)
    q = np.abs(x) - geom.size
    outside = np.linalg.norm(np.maximum(q, 0), axis=1)
    return np.abs(outside + np.minimum(q.max(1), 0))


def _on_body_geoms(hand, body: np.ndarray, local: np.ndarray) -> np.ndarray:
    dist = np.full(len(body), np.inf)
    for g in hand.geoms:
        if g.type in (CAPSULE, BOX):
            sel = body == g.body
            dist[sel] = np.minimum(dist[sel], _distance_to_geom_surface(g, local[sel]))
    return dist


def test_surface_points_lie_on_the_collision_geometry():
    hand = load_hand(dtype=torch.float64)
    s = hand.surface
    body, local, normal = s.body.numpy(), s.local.numpy(), s.normal.numpy()
    assert len(s) == 2048 and sorted(body.tolist()) == body.tolist()
    assert np.allclose(np.linalg.norm(normal, axis=1), 1.0)
    forearm = body == 0
    assert forearm.sum() == 128  # capped: the big forearm mesh would otherwise take most points
    assert set(np.unique(body).tolist()) == {g.body for g in hand.geoms}, "every collision body gets points"
    d = _on_body_geoms(hand, body, local)
    assert np.nanmax(d[~forearm]) < 1e-9
    # Outward normals: a point nudged along its normal leaves the geometry.
    mesh_geom = next(g for g in hand.geoms if g.type == MESH)
    v = mesh_geom.to_body(mesh_geom.vertices)
    centre = v.mean(0)
    assert (((local[forearm] - centre) * normal[forearm]).sum(1) > 0).mean() > 0.95


def test_axis_spheres_stand_for_the_capsules_and_the_uncovered_points_for_the_rest(hand64):
    # every sphere lies on a capsule's axis with the capsule's radius, and spans it end to end
    capsules = [g for g in hand64.geoms if g.type == CAPSULE]
    centres, radii, bodies = hand64.spheres.local.numpy(), hand64.sphere_radius.numpy(), hand64.spheres.body.numpy()
    assert len(centres) == len(radii) > 0
    on_some_axis = np.zeros(len(centres), bool)
    for g in capsules:
        a, b = g.to_body(np.array([[0, 0, -g.size[1]], [0, 0, g.size[1]]]))
        t = np.clip(((centres - a) @ (b - a)) / ((b - a) @ (b - a)), 0, 1)
        on_axis = (np.linalg.norm(centres - (a + t[:, None] * (b - a)), axis=1) < 1e-9) & (bodies == g.body)
        assert on_axis.sum() >= 2 and np.allclose(radii[on_axis], g.size[0])
        span = np.linalg.norm(centres[on_axis][:, None] - centres[on_axis][None], axis=-1).max()
        assert span == pytest.approx(2 * g.size[1])
        on_some_axis |= on_axis
    assert on_some_axis.all()
    # the uncovered points are the surface points off every capsule: on the boxes and the forearm's mesh
    s, u = hand64.surface, hand64.uncovered
    d_capsule = np.full(len(u), np.inf)
    for g in capsules:
        sel = u.body.numpy() == g.body
        d_capsule[sel] = np.minimum(d_capsule[sel], _distance_to_geom_surface(g, u.local.numpy()[sel]))
    assert (d_capsule > 1e-4).all()
    assert 0 < len(u) < len(s)
    assert set(u.body.tolist()) == {g.body for g in hand64.geoms if g.type != CAPSULE}


def test_surface_sampling_is_deterministic_and_seeded():
    a = build_hand(n_surface=512, seed=0)  # bypass the cache: sample again
    b = load_hand(512, 0)
    c = build_hand(n_surface=512, seed=1)
    assert torch.equal(a.surface.local, b.surface.local) and torch.equal(a.surface.normal, b.surface.normal)
    assert not torch.equal(a.surface.local, c.surface.local)


def test_contact_candidates_are_palmar(hand64):
    """Finger candidates sit on their capsules, facing the palm side (-y of the palm at the zero pose)."""
    c = hand64.contacts
    body, local = c.body.numpy(), c.local.numpy()
    assert len(c) == 156
    assert np.max(_on_body_geoms(hand64, body, local)) < 1e-9
    zero = torch.zeros(1, 33, dtype=torch.float64)
    zero[0, 3], zero[0, 7] = 1.0, 1.0  # identity rotation
    rot, pos = hand64.link_frames(zero)
    world = hand64.contact_points(zero)[0].numpy()
    names = hand64.body_names
    palm = names.index("robot0:palm")
    for b in np.unique(body):
        f = finger_of(names[b])
        sel = body == b
        if f in ("ff", "mf", "rf", "lf"):
            capsule = next(g for g in hand64.geoms if g.body == b and g.type == CAPSULE)
            axis_world = (rot[0, b] @ torch.as_tensor(capsule.pos)).numpy() + pos[0, b].numpy()
            # outward direction from the capsule axis point at the same height
            out = world[sel] - axis_world
            out[:, 2] = np.where(np.abs(out[:, 2]) > capsule.size[0], 0, out[:, 2])
            assert (out[:, 1] < 0).all(), names[b]
        elif b == palm:
            y_palm = (world[sel] - pos[0, palm].numpy()) @ rot[0, palm].numpy()[:, 1]
            assert np.allclose(y_palm, -0.0111)  # the palm box's palmar face


def test_keypoint_pairs_join_different_fingers(hand64):
    names = hand64.body_names
    fingers = [finger_of(names[b]) for b in hand64.keypoints.body.tolist()]
    pairs = hand64.keypoint_pairs
    assert len(hand64.keypoints) == 30 and len(pairs) > 0
    assert all(fingers[i] != fingers[j] and i < j for i, j in pairs.tolist())
    assert None not in fingers


def test_point_transform_equals_per_point_gather(hand64):
    poses = random_poses(hand64, 8, seed=3)
    rot, pos = hand64.link_frames(poses)
    s = hand64.surface
    naive = torch.einsum("bnij,nj->bni", rot[:, s.body], s.local) + pos[:, s.body]
    assert torch.allclose(hand64.surface_points(poses), naive, atol=1e-12)
    naive_n = torch.einsum("bnij,nj->bni", rot[:, s.body], s.normal)
    assert torch.allclose(hand64.transform_normals(poses, s), naive_n, atol=1e-12)
    tips = hand64.fingertips(poses)
    assert tips.shape == (8, 5, 3)


def test_fk_gradients_are_finite(hand64):
    poses = random_poses(hand64, 4, seed=4).requires_grad_(True)
    hand64.surface_points(poses).sum().backward()
    assert torch.isfinite(poses.grad).all() and poses.grad.abs().sum() > 0


def test_hand_moves_between_dtypes():
    h = load_hand().to(torch.float64)
    assert (
        h.dtype == torch.float64 and h.surface.local.dtype == torch.float64 and h.tree.offset_pos.dtype == torch.float64
    )


def test_the_shadowhand_is_one_description_with_its_own_point_rules(hand64):
    """What the ShadowHand's model is made of comes from its description: its rules (the capsule patches,
    the palm grid, the capsule keypoints, fingers by body name), its fingertips and its joints."""
    desc = get_hand("shadow")
    assert isinstance(desc.point_rules, ShadowPointRules) and hand64.description is desc
    assert hand64.mjcf_joint_names == desc.mjcf_joint_names == MJCF_JOINT_NAMES
    assert hand64.joint_names == desc.joint_names == JOINT_NAMES
    # however it is named, one hand with the same arguments is one cached model
    assert load_hand() is load_hand(hand="shadow") is load_hand(2048, 0, torch.float32, desc)
    # 140 finger candidates (5 fingers × 28) + the palm grid; 15 finger capsules × 2 keypoints
    assert (len(hand64.surface), len(hand64.contacts), len(hand64.keypoints)) == (2048, 156, 30)
    assert len(hand64.keypoint_pairs) == 360
    groups = finger_groups(hand64)
    names = hand64.body_names
    assert [finger_of(names[int(hand64.contacts.body[g[0]])]) for g in groups] == sorted(FINGERS)
    assert [len(g) for g in groups] == [28] * 5
    palm = hand64.contacts.body == names.index("robot0:palm")
    assert int(palm.sum()) == 16 and not set(torch.cat(groups).tolist()) & set(torch.nonzero(palm)[:, 0].tolist())
    assert desc.point_rules.fingers(names, hand64.tree.parent) == tuple(finger_of(n) for n in names)
