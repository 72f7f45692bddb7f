"""Every hand end to end after generation: the commands' ``--hand`` (eval, view, export, data convert|check,
info), DexGraspBench's LEAP and Allegro both ways, the viewer and the trajectories drawing the grasps' hand."""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
import trimesh

from dgb_files import without_visual_meshes
from evograsp.cli import main
from evograsp.data import GraspSet, ObjectRef
from evograsp.data import dexgraspbench as dgb
from evograsp.data.format import check_hand
from evograsp.errors import InputError
from evograsp.hand import get_hand, load_hand
from evograsp.hand.registry import MENAGERIE
from evograsp.pose import matrix_to_rot6d, random_rotations
from evograsp.sampling.defaults import sampling_defaults

#: a DexGraspBench checkout (its hand files; the FK check against them)
DGB_ROOT = os.environ.get("EVOGRASP_DGB_ROOT")
IDENTITY_6D = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]


def _random_poses(hand: str, n: int, seed: int) -> torch.Tensor:
    """Random poses of ``hand`` (float64): joints uniform in its limits, the ShadowHand's wrist straight (its
    DexGraspBench hand has none), a random root pose."""
    h = load_hand(dtype=torch.float64, hand=hand)
    g = torch.Generator().manual_seed(seed)
    q = h.joint_lower + (h.joint_upper - h.joint_lower) * torch.rand(n, h.num_joints, generator=g, dtype=torch.float64)
    q[:, : h.description.wrist_joints] = 0.0
    rot = random_rotations(n, g, dtype=torch.float64)
    return torch.cat([0.1 * torch.randn(n, 3, generator=g, dtype=torch.float64), matrix_to_rot6d(rot), q], 1)


def _open_poses(hand: str, n: int) -> torch.Tensor:
    """``n`` open hands 8 cm above the origin, not turned (translation, identity rot6d, open joints)."""
    desc = get_hand(hand)
    row = [0.0, 0.0, 0.08, *IDENTITY_6D, *desc.open_joints]
    poses = torch.tensor([row] * n)
    poses[:, 0] = torch.linspace(-0.01, 0.01, n)  # each grasp its own
    return poses


def _grasp_file(folder: Path, hand: str, n: int = 3, waypoints: bool = True) -> Path:
    """A tiny grasp file of ``hand``: ``n`` open hands over a 6 × 5 × 4 cm box (with their own pre-grasp and
    squeeze unless ``waypoints`` is False)."""
    folder.mkdir(parents=True, exist_ok=True)
    mesh = folder / "box.obj"
    trimesh.creation.box((0.06, 0.05, 0.04)).export(mesh)
    poses = _open_poses(hand, n)
    extras = {}
    if waypoints:
        pre = poses.clone()
        pre[:, 2] += 0.005
        sq = poses.clone()
        sq[:, 9:] += 0.05
        extras = {"pregrasp": pre, "squeeze": sq}
    gs = GraspSet(poses, torch.zeros(n, dtype=torch.long), [ObjectRef("box", str(mesh), 1.0)], extras, hand=hand)
    return gs.save(folder / f"{hand}.safetensors")


def _run(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _one_line_error(code: int, err: str, *words: str) -> None:
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("evograsp: error:"), err
    for w in words:
        assert w in lines[0], (w, lines[0])


# --- DexGraspBench's hands ------------------------------------------------------------------------


@pytest.mark.parametrize("hand", ["shadow", "leap", "allegro"])
def test_every_hand_s_grasps_go_to_dexgraspbench_and_back_exactly(hand):
    poses = _random_poses(hand, 64, 0)
    qpos = dgb.canonical_to_qpos(poses, hand)
    spec = dgb.dgb_hand(hand)
    assert qpos.shape == (64, spec.qpos_dim) and np.allclose(np.linalg.norm(qpos[:, 3:7], axis=1), 1.0)
    back = dgb.qpos_to_canonical(qpos, hand)
    assert (back - poses).abs().max() < 1e-6
    assert np.abs(dgb.canonical_to_qpos(back, hand) - qpos).max() < 1e-6


@pytest.mark.parametrize("hand", ["leap", "allegro"])
def test_leap_and_allegro_joints_are_dexgraspbench_s_by_name_in_order_and_sign(hand):
    desc, spec = get_hand(hand), dgb.dgb_hand(hand)
    assert spec.joint_names == desc.mjcf_joint_names and spec.qpos_dim == 7 + 16
    assert np.all(spec.sign == 1.0) and spec.frame_body == desc.root_body
    poses = _random_poses(hand, 8, 1)
    assert np.array_equal(dgb.canonical_to_qpos(poses, hand)[:, 7:], poses[:, 9:].numpy())


@pytest.mark.parametrize("hand, folder", [("leap", "leap_hand"), ("allegro", "wonik_allegro")])
def test_dexgraspbench_s_root_is_where_the_menagerie_file_places_the_palm(hand, folder):
    """DexGraspBench keeps the file's palm placement (its root is the file's world frame); ours drops it."""
    root = ET.parse(MENAGERIE / folder / "right_hand.xml").getroot()
    palm = root.find(f"./worldbody/body[@name='{get_hand(hand).root_body}']")
    pos = np.array([float(x) for x in palm.get("pos", "0 0 0").split()])
    quat = np.array([float(x) for x in palm.get("quat", "1 0 0 0").split()])
    placed = np.zeros(9)
    mujoco.mju_quat2Mat(placed, quat / np.linalg.norm(quat))
    placed = placed.reshape(3, 3)
    # a palm at the origin, not turned: DexGraspBench's root is the inverse of the file's placement
    pose = torch.tensor([[0.0, 0.0, 0.0, *IDENTITY_6D, *get_hand(hand).open_joints]], dtype=torch.float64)
    q = dgb.canonical_to_qpos(pose, hand)[0]
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, q[3:7])
    rot = rot.reshape(3, 3)
    assert np.allclose(rot @ placed, np.eye(3), atol=1e-12)
    assert np.allclose(rot @ pos + q[:3], 0.0, atol=1e-12)


def _their_model(hand: str) -> mujoco.MjModel:
    """DexGraspBench's hand file of ``hand`` as MuJoCo compiles it (its meshes, visual only, left out where
    the checkout lacks them; skips where the file cannot be read)."""
    path = Path(DGB_ROOT) / dgb.dgb_hand(hand).xml
    root = ET.parse(path).getroot()
    inc = root.find("include")
    if inc is not None and not (path.parent / inc.get("file")).is_file():
        pytest.skip(f"{path} includes {inc.get('file')}, absent from the checkout")
    if inc is not None:
        return mujoco.MjModel.from_xml_path(str(path))
    return without_visual_meshes(path)


@pytest.mark.skipif(not DGB_ROOT, reason="EVOGRASP_DGB_ROOT (a DexGraspBench checkout) unset")
@pytest.mark.parametrize("hand", ["leap", "allegro"])
def test_every_body_sits_where_dexgraspbench_s_own_hand_file_puts_it(hand):
    m = _their_model(hand)
    d = mujoco.MjData(m)
    spec = dgb.dgb_hand(hand)
    assert tuple(m.joint(i).name for i in range(m.njnt)) == spec.joint_names
    h = load_hand(dtype=torch.float64, hand=hand)
    poses = _random_poses(hand, 200, 2)
    qpos = dgb.canonical_to_qpos(poses, hand)
    _, pos = h.link_frames(poses)
    worst = 0.0
    for i in range(len(poses)):
        d.qpos[:] = qpos[i, 7:]
        mujoco.mj_kinematics(m, d)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, qpos[i, 3:7])
        for k, name in enumerate(h.body_names):
            theirs = rot.reshape(3, 3) @ d.xpos[m.body(name).id] + qpos[i, :3]
            worst = max(worst, float(np.linalg.norm(theirs - pos[i, k].numpy())))
    assert worst < 1e-9  # the same Menagerie model: exact (docs/HANDS.md, "DexGraspBench's hands")


def test_the_shadowhand_s_dexgraspbench_map_keeps_its_names_and_constants():
    shadow = dgb.DGB_HANDS["shadow"]
    assert shadow.joint_names == dgb.DGB_JOINT_NAMES and len(shadow.joint_names) == 22
    assert shadow.root_rot is None and shadow.frame_body == dgb.PALM_BODY == "robot0:palm"
    assert np.array_equal(dgb.ROOT_IN_PALM, [0.0, 0.0, -0.034]) and shadow.source == tuple(range(2, 24))


def test_a_hand_dexgraspbench_lacks_or_a_wrong_length_is_one_line():
    with pytest.raises(InputError, match="unknown hand"):
        dgb.dgb_hand("nohand")
    with pytest.raises(InputError, match=r"shape \(N, 23\)"):
        dgb.qpos_to_canonical(np.zeros((2, 29)), "leap")
    with pytest.raises(InputError, match=r"leap hand poses must have shape \(N, 25\)"):
        dgb.canonical_to_qpos(torch.zeros(2, 33), "leap")


def test_leap_grasps_export_to_dexgraspbench_and_convert_back_with_hand_leap(tmp_path, capsys):
    src = _grasp_file(tmp_path / "in", "leap")
    code, out, err = _run(capsys, "export", src, "--out", tmp_path / "dgb", "--hand", "leap")
    assert code == 0, err
    assert "leap hand" in out
    index = json.loads((tmp_path / "dgb" / "index.json").read_text())
    assert index["hand"] == "leap" and index["dexgraspbench_hand"] == "leap" and len(index["grasps"]) == 3
    d = dgb.read_npy_dict(tmp_path / "dgb" / index["grasps"][0]["file"])
    assert all(d[k].shape == (23,) for k in dgb.QPOS_KEYS)
    # read as the ShadowHand's (the default) it is refused, saying which hands have that length
    code, _, err = _run(capsys, "data", "convert", "--format", "dexgraspbench", "--root", tmp_path / "dgb", "--out",
                        tmp_path / "never.safetensors")  # fmt: skip
    _one_line_error(code, err, "29 finite numbers", "leap or allegro")
    assert not (tmp_path / "never.safetensors").exists()
    back = tmp_path / "back.safetensors"
    code, out, err = _run(capsys, "data", "convert", "--format", "dexgraspbench", "--root", tmp_path / "dgb",
                          "--out", back, "--hand", "leap")  # fmt: skip
    assert code == 0, err
    a, b = GraspSet.load(src), GraspSet.load(back)
    assert b.hand == "leap" and (a.poses - b.poses).abs().max() < 1e-6
    for key in ("pregrasp", "squeeze"):
        assert (a.extras[key] - b.extras[key]).abs().max() < 1e-6
    code, out, err = _run(capsys, "data", "check", "--format", "dexgraspbench", "--root", tmp_path / "dgb",
                          "--hand", "leap", "--json", tmp_path / "check.json")  # fmt: skip
    assert code == 0, err
    assert json.loads((tmp_path / "check.json").read_text())["hand"] == "leap"


# --- one check of the --hand, every command ---------------------------------------------------------


def test_check_hand_passes_the_hand_and_names_the_one_to_pass_otherwise(tmp_path):
    gs = GraspSet.load(_grasp_file(tmp_path, "leap", 1))
    assert check_hand(gs, "leap", "x") is gs
    with pytest.raises(InputError, match=r"^g\.safetensors: grasps of the leap hand; pass --hand leap$"):
        check_hand(gs, "shadow", "g.safetensors")
    with pytest.raises(InputError, match="unknown hand"):
        check_hand(gs, "nohand", "g.safetensors")


def test_every_command_refuses_grasps_of_another_hand_in_one_line_before_writing(tmp_path, capsys):
    src = _grasp_file(tmp_path / "in", "allegro", 2)
    out = tmp_path / "out"
    runs = {
        "eval": ("eval", src, "--json", out / "e.json"),
        "view": ("view", src, "--html", out / "v.html"),
        "export": ("export", src, "--out", out / "dgb"),
        "export json": ("export", src, "--format", "json", "--out", out / "t.json"),
        "convert": ("data", "convert", "--format", "grasps", "--root", src, "--out", out / "c.safetensors"),
        "check": ("data", "check", "--format", "grasps", "--root", src, "--json", out / "k.json"),
    }
    for name, argv in runs.items():
        code, _, err = _run(capsys, *argv, "--hand", "leap")
        _one_line_error(code, err, f"{src}: grasps of the allegro hand; pass --hand allegro")
        assert not out.exists(), name
    # the benchmark datasets are the ShadowHand's
    code, _, err = _run(capsys, "eval", "--format", "grasps", "--root", src)  # the default --hand: shadow
    _one_line_error(code, err, "pass --hand allegro")


def test_info_describes_the_hand_asked_for(capsys):
    code, out, err = _run(capsys, "info", "--hand", "leap")
    assert code == 0, err
    assert "hand: leap" in out and "16 joints" in out and "root palm" in out and "hand=leap" in out
    assert f"grasp defaults: CM-4 guided + project {sampling_defaults('leap').project_steps}, best of 3" in out
    code, _, err = _run(capsys, "info", "--hand", "nohand")
    _one_line_error(code, err, "unknown hand 'nohand'")


# --- the viewer and the trajectories draw the grasps' hand ----------------------------------------


@pytest.mark.parametrize("hand", ["leap", "allegro"])
def test_the_viewer_draws_a_hand_without_visual_meshes_as_its_collision_geometry(hand):
    from evograsp.view import grasp_scene, hand_parts, scene_payload

    h = load_hand(hand=hand)
    poses = _open_poses(hand, 2)
    scene = grasp_scene(trimesh.creation.box((0.06, 0.05, 0.04)), poses, hand=hand)
    assert scene.hand == hand and scene.grasps[0].frames.shape == (len(h.body_names), 4, 4)
    assert {p.body for p in hand_parts(hand)} == {g.body for g in h.geoms}
    # the drawn hand is where the judge's surface points are: each on a part of its body (every part convex,
    # so a point on it lies on the plane of some face and inside all the others; capsules tessellated: < 1 mm)
    pts = h.surface_points(poses[:1].float())[0].double().numpy()
    body = h.surface.body.numpy()
    off = np.full(len(pts), np.inf)
    frames = scene.grasps[0].frames.astype(np.float64)
    for part in hand_parts(hand):
        m = trimesh.Trimesh(part.vertices, part.faces, process=False)
        m.apply_transform(frames[part.body])
        sel = body == part.body
        height = np.einsum("pfk,fk->pf", pts[sel, None] - m.triangles[None, :, 0], m.face_normals)
        off[sel] = np.minimum(off[sel], np.abs(height.max(1)))  # 0 on the part's surface
    assert off.max() < 1e-3
    payload = scene_payload([scene])
    assert len(payload["hand"]) == len(hand_parts(hand)) and max(p["body"] for p in payload["hand"]) < len(h.body_names)
    shadow = grasp_scene(trimesh.creation.box((0.06, 0.05, 0.04)), _open_poses("shadow", 1))
    with pytest.raises(InputError, match="different hands"):
        scene_payload([scene, shadow])
    with pytest.raises(InputError, match=r"shape \(N, 25\)"):
        grasp_scene(trimesh.creation.box((0.06, 0.05, 0.04)), torch.zeros(1, 33), hand=hand)


def test_the_view_command_writes_leap_grasps_with_hand_leap(tmp_path, capsys):
    from evograsp.commands.view_cmd import load_scenes
    from evograsp.view import hand_parts

    src = _grasp_file(tmp_path / "in", "leap", 2)
    code, _, err = _run(capsys, "view", src, "--html", tmp_path / "v.html", "--glb", tmp_path / "v.glb",
                          "--hand", "leap")  # fmt: skip
    assert code == 0, err
    assert (tmp_path / "v.html").stat().st_size > 0 and (tmp_path / "v.glb").stat().st_size > 0
    (scene,) = load_scenes(src)  # without a --hand: the file's
    assert scene.hand == "leap"
    glb = trimesh.load(tmp_path / "v.glb")  # one mesh per hand part (and label colour: all unlabelled here)
    assert sum(name.startswith("hand_") for name in glb.geometry) == len(hand_parts("leap"))


def test_leap_trajectories_name_its_joints_and_its_root(tmp_path, capsys):
    src = _grasp_file(tmp_path / "in", "leap", 2)
    code, _, err = _run(capsys, "export", src, "--format", "json", "--out", tmp_path / "t.json", "--hand", "leap")
    assert code == 0, err
    doc = json.loads((tmp_path / "t.json").read_text())
    desc = get_hand("leap")
    assert doc["hand"] == "leap" and doc["root_body"] == desc.root_body == "palm"
    g = doc["grasps"][0]
    assert g["joint_names"] == list(desc.mjcf_joint_names) and len(g["points"][1]["positions"]) == 16
    # the grasp point is the file's pose: the root at its translation, the joints its joints
    gs = GraspSet.load(src)
    assert np.allclose(g["points"][1]["root"]["position"], gs.poses[0, :3].double().numpy())
    assert np.allclose(g["points"][1]["positions"], gs.poses[0, 9:].double().numpy())
