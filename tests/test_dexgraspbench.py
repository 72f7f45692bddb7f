"""DexGraspBench: its grasp layout both ways, its hand mapped onto ours by FK, and its test rebuilt on our
simulator (protocol ``dexgraspbench``)."""

from __future__ import annotations

import io
import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
import trimesh

from evograsp.data import GraspSet, load_dataset
from evograsp.data import dexgraspbench as dgb
from evograsp.errors import InputError
from evograsp.hand import load_hand
from evograsp.objects import object_from_mesh
from evograsp.pose import make_pose, matrix_to_rot6d, random_rotations
from evograsp.sim import DEFAULT_PROTOCOL, PROTOCOL_DEXGRASPBENCH, PROTOCOL_V3, evaluate_object, get_protocol

#: a DexGraspBench checkout with Menagerie's shadow_hand in third_party (the FK check against its hand file)
DGB_ROOT = os.environ.get("EVOGRASP_DGB_ROOT")


def _random_poses(n: int, seed: int, wrist: bool = True) -> torch.Tensor:
    hand = load_hand(dtype=torch.float64)
    g = torch.Generator().manual_seed(seed)
    lo, hi = hand.joint_lower, hand.joint_upper
    q = lo + (hi - lo) * torch.rand(n, 24, generator=g, dtype=torch.float64)
    if not wrist:
        q[:, :2] = 0.0
    rot = random_rotations(n, g, dtype=torch.float64)
    t = 0.1 * torch.randn(n, 3, generator=g, dtype=torch.float64)
    return torch.cat([t, matrix_to_rot6d(rot), q], 1)


def test_dexgraspbench_qpos_converts_both_ways_exactly():
    poses = _random_poses(64, 0, wrist=False)
    qpos = dgb.canonical_to_qpos(poses)
    assert qpos.shape == (64, 29)
    assert np.allclose(np.linalg.norm(qpos[:, 3:7], axis=1), 1.0)
    back = dgb.qpos_to_canonical(qpos)
    assert torch.allclose(back, poses, atol=1e-9)
    assert np.abs(dgb.canonical_to_qpos(back) - qpos).max() < 1e-9


def test_the_wrist_folds_into_the_dexgraspbench_root_with_every_finger_where_it_was():
    hand = load_hand(dtype=torch.float64)
    poses = _random_poses(32, 1, wrist=True)
    assert poses[:, 9:11].abs().min() > 0  # the wrist is bent
    folded = dgb.qpos_to_canonical(dgb.canonical_to_qpos(poses))
    assert torch.all(folded[:, 9:11] == 0)
    tips = hand.fingertips(poses)
    assert torch.allclose(hand.fingertips(folded), tips, atol=1e-9)
    assert not torch.allclose(folded[:, :3], poses[:, :3], atol=1e-3)  # the root moved to keep them there


def test_joint_signs_flip_on_ffj4_mfj4_thj2_thj1_only():
    flipped = [n for n, s in zip(dgb.DGB_JOINT_NAMES, dgb.DGB_JOINT_SIGN) if s < 0]
    assert flipped == ["rh_FFJ4", "rh_MFJ4", "rh_THJ2", "rh_THJ1"]
    assert dgb.DGB_JOINT_NAMES[0] == "rh_FFJ4" and dgb.DGB_JOINT_NAMES[-1] == "rh_THJ1"


@pytest.mark.skipif(not DGB_ROOT, reason="EVOGRASP_DGB_ROOT (a DexGraspBench checkout with its Menagerie hand) unset")
def test_fingertips_agree_with_dexgraspbench_s_own_hand_file_by_fk():
    xml = Path(DGB_ROOT) / "assets" / "hand" / "shadow" / "right_hand.xml"
    m = mujoco.MjModel.from_xml_path(str(xml))
    d = mujoco.MjData(m)
    assert tuple(m.joint(i).name for i in range(m.njnt)) == dgb.DGB_JOINT_NAMES
    hand = load_hand(dtype=torch.float64)
    poses = _random_poses(1000, 2, wrist=True)
    qpos = dgb.canonical_to_qpos(poses)
    _, pos = hand.link_frames(poses)
    worst = {}
    for finger in ("ff", "mf", "rf", "lf", "th"):
        k = hand.body_names.index(f"robot0:{finger}distal")
        b = m.body(f"rh_{finger}distal").id
        err = []
        for i in range(len(poses)):
            d.qpos[:] = qpos[i, 7:]
            mujoco.mj_kinematics(m, d)
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, qpos[i, 3:7])
            err.append(np.linalg.norm(rot.reshape(3, 3) @ d.xpos[b] + qpos[i, :3] - pos[i, k].numpy()))
        worst[finger] = 1e3 * max(err)
    assert max(worst["ff"], worst["mf"], worst["rf"]) < 1e-6
    assert worst["th"] < 0.5 and worst["lf"] < 2.0  # the two hand files place these a little differently


def _object_folder(root: Path) -> Path:
    """A DexGraspBench object folder (its processed layout) of a 6 × 5 × 4 cm box."""
    box = trimesh.creation.box((0.06, 0.05, 0.04))
    folder = root / "assets" / "object" / "box"
    dgb.write_object_folder(folder, [(box.vertices, box.faces)], float(box.volume))
    return folder


def _grasp_folder(root: Path, n: int) -> Path:
    _object_folder(root)
    poses = _random_poses(2 * n, 3, wrist=False)
    out = root / "graspdata"
    for s, scale in enumerate((1.0, 0.8)):
        folder = out / "box" / dgb.scale_folder(scale)
        folder.mkdir(parents=True)
        for i in range(n):
            p = poses[s * n + i : s * n + i + 1]
            qp = {k: dgb.canonical_to_qpos(p)[0] for k in dgb.QPOS_KEYS}
            qp["squeeze_qpos"][7:] += 0.05
            dgb.save_grasp_dict(folder / f"{i}.npy", dgb.grasp_dict("assets/object/box", scale, qp))
    return out


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "evograsp.cli", *args], capture_output=True, text=True)


def test_a_dexgraspbench_folder_converts_and_exports_back_to_the_same_files(tmp_path):
    src = _grasp_folder(tmp_path / "dgb", 3)
    gs = load_dataset("dexgraspbench", src)
    assert len(gs) == 6 and [o.name for o in gs.objects] == ["box@0.8", "box@1"]
    assert set(gs.extras) == {"pregrasp", "squeeze"} and gs.info["files"][0] == "box/scale080_pose000/0.npy"
    r = _cli("data", "convert", "--format", "dexgraspbench", "--root", str(src), "--out", str(tmp_path / "g.st"))
    assert r.returncode == 0, r.stderr
    r = _cli("export", str(tmp_path / "g.st"), "--format", "dexgraspbench", "--out", str(tmp_path / "back"))
    assert r.returncode == 0, r.stderr
    index = json.loads((tmp_path / "back" / "index.json").read_text())
    assert [e["index"] for e in index["grasps"]] == list(range(6)) and index["waypoints"] == "the grasps' own"
    for f in sorted(src.glob("*/*/*.npy")):
        a, b = dgb.read_npy_dict(f), dgb.read_npy_dict(tmp_path / "back" / f.relative_to(src))
        for k in dgb.QPOS_KEYS:
            assert np.abs(a[k] - b[k]).max() < 1e-6, k
        assert b["obj_scale"] == a["obj_scale"]
        assert Path(b["obj_path"]).resolve() == (tmp_path / "dgb" / "assets" / "object" / "box").resolve()
    for out, says in ((tmp_path / "back", "not an empty folder"), (tmp_path / "g.st" / "sub", "is a file")):
        r = _cli("export", str(tmp_path / "g.st"), "--out", str(out))
        assert r.returncode == 2 and says in r.stderr and "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1


def test_a_grasp_without_waypoints_is_exported_with_the_protocol_s_and_its_object_written(tmp_path):
    box = trimesh.creation.box((0.06, 0.05, 0.04))
    mesh = tmp_path / "box.obj"
    box.export(mesh)
    from evograsp.data.format import ObjectRef

    poses = _random_poses(2, 4, wrist=True).float()
    GraspSet(poses, torch.zeros(2, dtype=torch.long), [ObjectRef("box", str(mesh), 1.0)]).save(tmp_path / "g.st")
    r = _cli("export", str(tmp_path / "g.st"), "--out", str(tmp_path / "out"), "--protocol", "dexgraspbench")
    assert r.returncode == 0, r.stderr
    f = tmp_path / "out" / "box" / "scale100_pose000" / "0.npy"
    d = dgb.read_npy_dict(f)
    assert dgb.object_folder_info(Path(d["obj_path"])) is not None and d["obj_scale"] == 1.0
    # the grasp is the file's pose (its wrist folded into the root); the squeeze closes, the pre-grasp opens
    assert np.abs(d["grasp_qpos"] - dgb.canonical_to_qpos(poses.double())[0]).max() < 1e-6
    p = PROTOCOL_DEXGRASPBENCH
    assert np.linalg.norm(d["pregrasp_qpos"][:3] - d["grasp_qpos"][:3]) == pytest.approx(p.pregrasp_distance, rel=1e-4)


def test_reading_a_dexgraspbench_file_never_runs_a_pickled_callable(tmp_path):
    class Evil:
        def __reduce__(self):
            return (os.system, ("touch " + str(tmp_path / "pwned"),))

    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asarray({"obj_path": Evil()}, dtype=object), allow_pickle=True)
    (tmp_path / "0.npy").write_bytes(buf.getvalue())
    with pytest.raises(InputError, match="not a readable"):
        dgb.read_npy_dict(tmp_path / "0.npy")
    assert not (tmp_path / "pwned").exists()
    assert pickle is not None


def test_the_dexgraspbench_protocol_keeps_its_constants_and_its_sources():
    p = get_protocol("dexgraspbench")
    assert p is PROTOCOL_DEXGRASPBENCH and p.execution == "staged"
    assert (p.friction, p.torsional_friction) == (0.6, 0.02) and p.fixed_mass == 0.1
    assert p.acceleration * p.fixed_mass == pytest.approx(1.0)  # 10 × mass
    assert p.steps(p.stage_time / p.stage_substeps) == 10 and p.steps(p.push_check_interval) == 50
    assert p.max_displacement == 0.05 and np.degrees(p.max_rotation) == pytest.approx(15.0, abs=1e-4)
    assert p.max_pregrasp_contact_depth == 0.01 and p.motion_from_start and p.couple_joints and p.rigid_wrist
    doc = (Path(__file__).resolve().parents[1] / "docs" / "EVAL.md").read_text()
    assert "Protocol dexgraspbench" in doc and "fc_mocap.py" in doc


@pytest.fixture(scope="module")
def box():
    return object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.04)), "box")


def test_a_pre_grasp_inside_the_object_fails_before_the_test_starts(box):
    inside = make_pose(torch.tensor([[0.0, 0.0, -0.29]]), torch.eye(3)[None], torch.zeros(1, 24))
    pre = inside.clone()
    res = evaluate_object(box, inside, "dexgraspbench", workers=1, progress=False, waypoints=(pre, inside.clone()))
    assert res.blocked[0] and not res.suc1[0] and res.pregrasp_contact_mm[0] > 10
    assert res.reasons()[0].startswith("pre-grasp inside the object")


def test_an_empty_hand_far_from_the_object_lets_it_go(box):
    far = make_pose(torch.tensor([[0.3, 0.0, 0.0]]), torch.eye(3)[None], torch.zeros(1, 24))
    res = evaluate_object(box, far, "dexgraspbench", workers=1, progress=False)
    assert not res.blocked[0] and res.contact_pen_mm[0] == 0 and res.pregrasp_contact_mm[0] == 0
    # nothing holds the object, but nothing pushes it during the execution either: the first push takes it
    assert not res.suc1[0] and res.squeeze_held[0] and (res.displacement_mm[0] >= 50).all()
    assert res.reasons()[0] == "let go under the +x push"


def test_v3_is_the_default_the_field_s_test_with_v2_s_depth_gate():
    assert DEFAULT_PROTOCOL is PROTOCOL_V3 and get_protocol() is PROTOCOL_V3 and get_protocol("v3") is PROTOCOL_V3
    a, b = PROTOCOL_V3.to_json(), PROTOCOL_DEXGRASPBENCH.to_json()
    differ = {k for k in a if a[k] != b[k]}
    assert differ == {"version", "max_penetration", "hand_geometry"} and PROTOCOL_V3.max_penetration == 0.005
    assert (PROTOCOL_V3.hand_geometry, PROTOCOL_DEXGRASPBENCH.hand_geometry) == ("own", "benchmark")


def test_under_v3_a_hand_sunk_into_the_object_fails_whatever_the_simulation_says(box):
    sunk = make_pose(torch.tensor([[0.0, 0.0, -0.29]]), torch.eye(3)[None], torch.zeros(1, 24))
    outside = make_pose(torch.tensor([[0.3, 0.0, 0.0]]), torch.eye(3)[None], torch.zeros(1, 24))
    res = evaluate_object(box, sunk, "v3", workers=1, progress=False, waypoints=(outside, sunk.clone()))
    assert res.pen_mm[0] > 5 and not res.admissible[0] and not res.suc1[0] and not res.blocked[0]


def _moved(gs, how: str):
    """A copy of the grasps moved 2 cm into the object (root → object centre) or 10 cm away from it."""
    from evograsp.objects import load_object

    out = gs.subset(torch.arange(len(gs)))
    hand = load_hand(dtype=torch.float64)
    palm = hand.link_frames(out.poses.double())[1][:, hand.body_names.index("robot0:palm")]
    for k, ref in enumerate(out.objects):
        idx = gs.indices_of(k)
        if not len(idx):
            continue
        c = load_object(ref.mesh, ref.scale).points.double().mean(0)
        d = (c - out.poses[idx, :3].double()) if how == "in" else (palm[idx] - c)
        step = 0.02 if how == "in" else 0.10
        out.poses[idx, :3] += (step * d / d.norm(dim=1, keepdim=True)).float()
    return out


@pytest.mark.slow
@pytest.mark.shared
def test_under_v3_real_multidex_grasps_mostly_hold_and_broken_copies_do_not(multidex_root):
    from evograsp.sim import evaluate_set

    gs = load_dataset("multidex", multidex_root, split="test", limit=2)
    gs = gs.subset(torch.cat([gs.indices_of(k) for k in range(5)]))
    rate = {}
    for case, g in (("real", gs), ("in", _moved(gs, "in")), ("away", _moved(gs, "away"))):
        rate[case] = evaluate_set(g, protocol="v3", workers=2, progress=False).summary()["suc6"]
    # bench/results/protocol_v3.json on 80 grasps: real 0.49, 2 cm in 0.03, 10 cm away 0.00
    assert rate["real"] >= 0.3 and rate["in"] <= 0.1 and rate["away"] == 0.0, rate
