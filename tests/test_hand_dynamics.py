"""The judge per hand: v3 simulates a hand with its own servo, joint and mount constants where its description
brings them (LEAP and Allegro: DexGraspBench's), the ShadowHand with v3's own, unchanged; the pre-grasp gate also
refuses a hand that overlaps itself (docs/EVAL.md, "Per hand")."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
import trimesh

from dgb_files import without_visual_meshes
from evograsp.errors import InputError
from evograsp.hand import HandDynamics, get_hand
from evograsp.objects import object_from_mesh
from evograsp.sim import evaluate_object
from evograsp.sim import shake as S
from evograsp.sim.protocol import PROTOCOL_V2, PROTOCOL_V3, PROTOCOL_V3_TABLE, get_protocol
from evograsp.sim.scene import MOUNT_BODY, build_scene

IDENTITY_6D = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
#: a DexGraspBench checkout (its hand files: the constants checked against them)
DGB_ROOT = os.environ.get("EVOGRASP_DGB_ROOT")
#: the protocol fields a hand's own dynamics may replace
DYNAMICS_FIELDS = {
    "kp", "kv", "servo_force_limited", "servo_ctrl_limited", "joint_damping", "joint_armature",
    "joint_frictionloss", "welded_root", "root_weld_timeconst", "root_mount",
}  # fmt: skip


def _box(size=0.02, z=0.5):
    box = trimesh.creation.box((size, size, size))
    box.apply_translation((0.0, 0.0, z))
    return [(np.asarray(box.vertices), np.asarray(box.faces))]


def _scene(hand: str, protocol=PROTOCOL_V3):
    desc = get_hand(hand)
    p = protocol.for_hand(desc)
    return build_scene(desc.xml(), desc.mjcf_joint_names, _box(), p, desc.root_body, desc.wrist_joints, desc.arm_bodies)


def test_v3_judges_leap_with_dexgraspbench_s_leap_constants():
    p = get_protocol("v3").for_hand(get_hand("leap"))
    assert p.version == "v3"
    # DexGraspBench's assets/hand/leap/right_hand.xml (Menagerie's <default>) and src/util/hand_util.py's mount
    assert (p.kp, p.kv, p.servo_force_limited, p.servo_ctrl_limited) == (3.0, 0.01, False, True)
    assert (p.joint_damping, p.joint_armature, p.joint_frictionloss) == (0.03, 0.0, 0.001)
    assert (p.welded_root, p.root_weld_timeconst, p.root_mount) == (True, 0.02, (0.0, 0.0, 0.1))
    assert p.max_pregrasp_self_depth == 0.01 and p.max_pregrasp_contact_depth == 0.01
    # everything else is v3's
    same = {f.name for f in dataclasses.fields(p)} - DYNAMICS_FIELDS
    assert all(getattr(p, f) == getattr(PROTOCOL_V3, f) for f in same)
    # the squeeze of v3's rule presses LEAP's blocked fingers with v3's torque at its own gain
    assert p.squeeze_offset == pytest.approx(PROTOCOL_V3.squeeze_torque / 3.0)


def test_v3_judges_allegro_with_dexgraspbench_s_allegro_constants():
    p = get_protocol("v3").for_hand(get_hand("allegro"))
    assert p.version == "v3"
    # DexGraspBench's assets/hand/allegro/right_hand.xml (its <default>) and src/util/hand_util.py's mount
    assert (p.kp, p.kv, p.servo_force_limited, p.servo_ctrl_limited) == (5.0, 0.0, False, True)
    assert (p.joint_damping, p.joint_armature, p.joint_frictionloss) == (0.1, 0.0, 0.0)
    assert (p.welded_root, p.root_weld_timeconst, p.root_mount) == (True, 0.02, (0.0, 0.0, 0.0))
    same = {f.name for f in dataclasses.fields(p)} - DYNAMICS_FIELDS
    assert all(getattr(p, f) == getattr(PROTOCOL_V3, f) for f in same)
    # its kp is v3's: the squeeze of v3's rule is the ShadowHand's offset, and the exported waypoints are unchanged
    assert p.squeeze_offset == PROTOCOL_V3.squeeze_offset == pytest.approx(0.1)


def _their_allegro() -> mujoco.MjModel:
    """DexGraspBench's Allegro hand file as MuJoCo compiles it, its visual meshes left out."""
    return without_visual_meshes(Path(DGB_ROOT) / "assets/hand/allegro/right_hand.xml")


@pytest.mark.skipif(not DGB_ROOT, reason="EVOGRASP_DGB_ROOT (a DexGraspBench checkout) unset")
def test_allegro_s_constants_are_those_of_dexgraspbench_s_own_allegro_file():
    theirs = _their_allegro()
    p = PROTOCOL_V3.for_hand(get_hand("allegro"))
    names = get_hand("allegro").mjcf_joint_names
    jids = [theirs.joint(n).id for n in names]
    assert [theirs.joint(theirs.actuator_trnid[a, 0]).name for a in range(theirs.nu)] == list(names)
    np.testing.assert_allclose(theirs.actuator_gainprm[:, 0], p.kp)
    np.testing.assert_allclose(theirs.actuator_biasprm[:, 2], -p.kv)
    assert not theirs.actuator_forcelimited.any() and not p.servo_force_limited
    assert theirs.actuator_ctrllimited.all() and p.servo_ctrl_limited
    np.testing.assert_allclose(theirs.actuator_ctrlrange, theirs.jnt_range[jids])
    dofs = theirs.jnt_dofadr[jids]
    np.testing.assert_allclose(theirs.dof_damping[dofs], p.joint_damping)
    np.testing.assert_allclose(theirs.dof_armature[dofs], p.joint_armature)
    np.testing.assert_allclose(theirs.dof_frictionloss[dofs], p.joint_frictionloss)
    # its weld holds the file's world frame, where the palm sits (turned, not moved): our palm frame's origin
    np.testing.assert_allclose(theirs.body_pos[theirs.body("palm").id], p.root_mount, atol=0)


def test_the_shadowhand_s_v3_is_v3_itself_and_unchanged():
    shadow = get_hand("shadow")
    assert shadow.dynamics is None
    assert PROTOCOL_V3.for_hand(shadow) is PROTOCOL_V3
    assert PROTOCOL_V3_TABLE.for_hand(shadow) is PROTOCOL_V3_TABLE
    p = PROTOCOL_V3
    # the servo, joint and mount constants v3 judged the ShadowHand with before hands brought their own
    assert (p.kp, p.kv, p.force_limit, p.servo_force_limited, p.servo_ctrl_limited) == (5.0, 0.0, 3.0, True, False)
    assert (p.joint_damping, p.joint_armature, p.joint_frictionloss) == (0.05, 0.0002, 0.01)
    assert (p.welded_root, p.root_mount, p.couple_joints, p.rigid_wrist) == (False, (0.0, 0.0, 0.0), True, True)
    assert (p.squeeze_torque, p.squeeze_offset, p.max_penetration) == (0.5, 0.1, 0.005)


def test_a_hand_without_its_own_constants_or_a_protocol_without_hand_dynamics_keeps_the_protocol_s():
    bare = dataclasses.replace(get_hand("allegro"), dynamics=None)
    assert PROTOCOL_V3.for_hand(bare) is PROTOCOL_V3
    assert not PROTOCOL_V2.hand_dynamics and PROTOCOL_V2.for_hand(get_hand("leap")) is PROTOCOL_V2
    with pytest.raises(InputError, match="kp"):
        HandDynamics(kp=0.0)
    with pytest.raises(InputError, match="root_mount"):
        HandDynamics(root_mount=(0.0, 0.1))


def test_the_leap_scene_has_its_servos_and_hangs_on_a_weld_at_its_mount():
    sc = _scene("leap")
    m = sc.model
    assert m.nu == 16
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], 3.0)
    np.testing.assert_allclose(m.actuator_biasprm[:, :3], [[0.0, -3.0, -0.01]] * 16)
    assert not m.actuator_forcelimited.any() and m.actuator_ctrllimited.all()
    jids = [m.joint(n).id for n in get_hand("leap").mjcf_joint_names]
    np.testing.assert_allclose(m.actuator_ctrlrange, m.jnt_range[jids])
    dofs = m.jnt_dofadr[jids]
    np.testing.assert_allclose(m.dof_damping[dofs], 0.03)
    np.testing.assert_allclose(m.dof_armature[dofs], 0.0)
    np.testing.assert_allclose(m.dof_frictionloss[dofs], 0.001)
    # the weld holds a mount 0.1 m behind the palm (+z of its frame); the palm goes where a pose puts it
    mount = m.body(MOUNT_BODY).id
    assert m.neq == 1 and m.eq_type[0] == mujoco.mjtEq.mjEQ_WELD and m.eq_obj2id[0] == mount
    np.testing.assert_allclose(m.eq_solref[0], [0.02, 1.0])
    assert m.body_parentid[m.body("palm").id] == mount
    quat = np.array([0.5, 0.5, -0.5, 0.5])
    S._place(sc, np.array([0.01, -0.02, 0.03]), quat, np.zeros(16))
    d = sc.data
    np.testing.assert_allclose(d.xpos[m.body("palm").id], [0.01, -0.02, 0.03], atol=1e-12)
    behind = np.empty(3)
    mujoco.mju_rotVecQuat(behind, np.array([0.0, 0.0, 0.1]), quat)
    np.testing.assert_allclose(d.mocap_pos[0], np.array([0.01, -0.02, 0.03]) + behind, atol=1e-12)
    pos, _ = sc.root_pose(*sc.mount_pose(np.array([0.1, 0.2, 0.3]), quat))
    np.testing.assert_allclose(pos, [0.1, 0.2, 0.3], atol=1e-12)


def test_the_allegro_scene_has_its_servos_and_hangs_on_a_weld_at_its_palm():
    sc = _scene("allegro")
    m = sc.model
    assert m.nu == 16
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], 5.0)
    np.testing.assert_allclose(m.actuator_biasprm[:, :3], [[0.0, -5.0, 0.0]] * 16)
    assert not m.actuator_forcelimited.any() and m.actuator_ctrllimited.all()
    jids = [m.joint(n).id for n in get_hand("allegro").mjcf_joint_names]
    np.testing.assert_allclose(m.actuator_ctrlrange, m.jnt_range[jids])
    dofs = m.jnt_dofadr[jids]
    np.testing.assert_allclose(m.dof_damping[dofs], 0.1)
    np.testing.assert_allclose(m.dof_armature[dofs], 0.0)
    np.testing.assert_allclose(m.dof_frictionloss[dofs], 0.0)
    # the weld holds the palm itself (no mount body): the palm and its target go where a pose puts it
    palm = m.body("palm").id
    assert sc.mount is None and m.nmocap == 1 and m.body_mocapid[palm] == -1
    assert m.neq == 1 and m.eq_type[0] == mujoco.mjtEq.mjEQ_WELD and m.eq_obj2id[0] == palm
    np.testing.assert_allclose(m.eq_solref[0], [0.02, 1.0])
    quat = np.array([0.5, 0.5, -0.5, 0.5])
    S._place(sc, np.array([0.01, -0.02, 0.03]), quat, np.array(get_hand("allegro").open_joints))
    np.testing.assert_allclose(sc.data.xpos[palm], [0.01, -0.02, 0.03], atol=1e-12)
    np.testing.assert_allclose(sc.data.mocap_pos[0], [0.01, -0.02, 0.03], atol=1e-12)


def test_the_shadowhand_scene_keeps_its_rigid_mocap_root_and_limited_servos():
    sc = _scene("shadow")
    m = sc.model
    assert sc.mount is None and sc.root_qadr is None and m.nmocap == 1
    assert m.body_mocapid[m.body(get_hand("shadow").root_body).id] == 0
    assert m.actuator_forcelimited.all() and not m.actuator_ctrllimited.any()
    np.testing.assert_allclose(m.actuator_biasprm[:, 2], 0.0)


def test_a_leap_pre_grasp_whose_fingers_cross_deeper_than_1_cm_fails_before_it_starts():
    desc = get_hand("leap")
    names = desc.mjcf_joint_names
    crossed = np.zeros(16)
    crossed[names.index("if_rot")], crossed[names.index("mf_rot")] = 1.0, -1.0  # index and middle overlap
    sc = _scene("leap")
    S._place(sc, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), crossed)
    assert S.self_contact_depth(sc) > 0.01 and S.contact_depth(sc) == 0.0
    S._place(sc, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(16))
    assert S.self_contact_depth(sc) == 0.0

    # the whole judge: the pre-grasp is blocked, with its reason (the hand 8 cm over a box, clear of it)
    obj = object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.04)), "box")
    row = [0.0, 0.0, 0.08, *IDENTITY_6D]
    poses = torch.tensor([row + list(crossed)], dtype=torch.float64)
    res = evaluate_object(obj, poses, protocol="v3", workers=1, progress=False, hand="leap")
    assert bool(res.blocked[0]) and not bool(res.suc6[0])
    assert res.pregrasp_self_mm[0] > 10.0
    assert res.reasons()[0].startswith("pre-grasp inside itself")
