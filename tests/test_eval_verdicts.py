"""`evograsp eval --json` lists every grasp's verdict in file order, so anyone can compare judges grasp by grasp."""

from __future__ import annotations

import json
import subprocess
import sys

import torch
import trimesh

from evograsp.data import GraspSet
from evograsp.data.format import ObjectRef
from evograsp.pose import make_pose


def test_eval_json_lists_each_grasp_with_its_index_object_success_depth_and_reason(tmp_path):
    for name, size in (("a", (0.06, 0.05, 0.04)), ("b", (0.05, 0.05, 0.05))):
        trimesh.creation.box(size).export(tmp_path / f"{name}.obj")
    far = make_pose(torch.tensor([[0.4, 0.0, 0.0]]), torch.eye(3)[None], torch.zeros(1, 24))
    inside = make_pose(torch.tensor([[0.0, 0.0, -0.29]]), torch.eye(3)[None], torch.zeros(1, 24))
    poses = torch.cat([far, inside, far, inside])
    objects = [ObjectRef("a", str(tmp_path / "a.obj")), ObjectRef("b", str(tmp_path / "b.obj"))]
    GraspSet(poses, torch.tensor([1, 0, 0, 1]), objects).save(tmp_path / "g.safetensors")
    out = tmp_path / "r.json"
    cmd = [sys.executable, "-m", "evograsp.cli", "eval", str(tmp_path / "g.safetensors"), "--json", str(out)]
    r = subprocess.run([*cmd, "--workers", "1", "--protocol", "v2"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    grasps = json.loads(out.read_text())["grasps"]
    assert [g["index"] for g in grasps] == [0, 1, 2, 3]  # file order, although the objects interleave
    assert [g["object"] for g in grasps] == ["b", "a", "a", "b"]
    assert set(grasps[0]) == {"index", "object", "success", "pen_mm", "reason"}
    assert not any(g["success"] for g in grasps)
    assert grasps[0]["reason"].startswith("let go under") and grasps[0]["pen_mm"] == 0
    assert grasps[1]["pen_mm"] > 10 and grasps[1]["reason"] != grasps[0]["reason"]
