"""`evograsp export --format json|npz`: grasps as robot trajectories, the judge's own waypoints at the judge's
times, in a file a JSON Schema checks; and `bench/replay.py`, which plays them in a scene of its own."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import jsonschema
import numpy as np
import pytest
import torch
import trimesh

from evograsp.cli import main
from evograsp.data import GraspSet
from evograsp.data.format import ObjectRef
from evograsp.hand import load_hand
from evograsp.objects import load_object
from evograsp.pose import make_pose, matrix_to_quat, rot6d_to_matrix
from evograsp.sim import PROTOCOL_V3
from evograsp.sim.pregrasp import fold_wrist, staged_waypoints
from evograsp.sim.trajectory import POINT_NAMES, export_trajectories, schema, trajectories

REPO = Path(__file__).resolve().parents[1]
BOX = (0.06, 0.05, 0.04)


def _poses() -> torch.Tensor:
    """Three grasps of the box: the palm 2 cm off its +y face with curled fingers (two finger links near
    enough to squeeze), the same 1 cm along x with a bent wrist, and one with a joint past its limit."""
    q = torch.zeros(3, 24, dtype=torch.float64)
    q[:, [3, 4, 5, 7, 8, 9, 11, 12, 13, 16, 17, 18]] = 0.5
    q[:, 19:24] = torch.tensor([0.3, 1.0, 0.0, 0.3, -0.5], dtype=torch.float64)
    q[1, :2] = torch.tensor([0.1, -0.2])
    q[2, 2] = 0.6  # FFJ4: its range ends at 0.349
    t = torch.tensor([[0.0, 0.045, -0.29], [0.01, 0.045, -0.29], [-0.01, 0.046, -0.29]], dtype=torch.float64)
    return make_pose(t, torch.eye(3, dtype=torch.float64).expand(3, 3, 3), q).float()


@pytest.fixture(scope="module")
def grasp_file(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("traj")
    trimesh.creation.box(BOX).export(d / "box.obj")
    trimesh.creation.icosphere(subdivisions=2, radius=0.03).export(d / "ball.obj")
    poses = torch.cat([_poses(), _poses()[:1]])
    objects = [ObjectRef("box", "box.obj"), ObjectRef("ball", "ball.obj")]
    GraspSet(poses[:3], torch.zeros(3, dtype=torch.long), objects[:1]).save(d / "box.safetensors")
    GraspSet(poses, torch.tensor([0, 0, 0, 1]), objects).save(d / "two.safetensors")
    return d / "box.safetensors"


@pytest.fixture(scope="module")
def exported(grasp_file) -> tuple[dict, Path]:
    out = grasp_file.parent / "box.json"
    assert main(["export", str(grasp_file), "--format", "json", "--out", str(out)]) == 0
    return json.loads(out.read_text()), out


def test_the_json_validates_against_the_schema_the_package_ships(exported):
    doc, _ = exported
    jsonschema.Draft202012Validator.check_schema(schema())
    jsonschema.validate(doc, schema())
    assert doc["format"] == "evograsp.trajectory/1" and doc["hand"] == "shadow" and doc["frame"] == "object"
    assert doc["table"] is None and doc["protocol"] == PROTOCOL_V3.version
    assert doc["object"] == {"name": "box", "mesh": "box.obj", "scale": 1.0}  # relative to the file's folder
    assert [g["index"] for g in doc["grasps"]] == [0, 1, 2]
    assert doc["grasps"][0]["joint_names"] == list(load_hand().mjcf_joint_names)
    # a wheel carries the schema: package data names it
    data = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["evograsp"]
    assert "data/schemas/*.json" in data
    broken = json.loads(json.dumps(doc))
    del broken["grasps"][0]["points"][2]  # no squeeze
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(broken, schema())


def test_the_grasp_point_is_the_grasp_file_s_pose_bit_for_bit(exported, grasp_file):
    doc, _ = exported
    gs = GraspSet.load(grasp_file)
    for g in doc["grasps"][:2]:  # the third has a joint past its limit (next test)
        (grasp,) = [p for p in g["points"] if p["name"] == "grasp"]
        pose = gs.poses[g["index"]]
        assert grasp["positions"] == [float(x) for x in pose[9:]]
        assert grasp["root"]["position"] == [float(x) for x in pose[:3]]
        rot = rot6d_to_matrix(pose[3:9].double()[None])
        quat = torch.tensor(grasp["root"]["quaternion"], dtype=torch.float64)
        assert torch.allclose(quat, matrix_to_quat(rot)[0], atol=1e-15) and abs(quat.norm() - 1) < 1e-12


def test_times_strictly_increase_stage_by_stage_and_every_position_lies_within_the_limits(exported):
    doc, _ = exported
    hand = load_hand(dtype=torch.float64)
    lo, hi = hand.joint_lower.tolist(), hand.joint_upper.tolist()
    p = PROTOCOL_V3
    for g in doc["grasps"]:
        names = [pt["name"] for pt in g["points"]]
        assert names == ["pregrasp", "grasp", "squeeze"] and set(names) <= set(POINT_NAMES)
        times = [pt["time_from_start"] for pt in g["points"]]
        assert times == [0.0, p.stage_time, 2 * p.stage_time] and all(a < b for a, b in itertools.pairwise(times))
        for pt in g["points"]:
            assert all(a <= x <= b for a, x, b in zip(lo, pt["positions"], hi)), pt["name"]
    assert doc["grasps"][2]["points"][1]["positions"][2] == pytest.approx(hi[2])  # clamped, as the judge clamps


def test_the_pregrasp_and_squeeze_are_staged_waypoints_own(exported, grasp_file):
    doc, _ = exported
    gs = GraspSet.load(grasp_file)
    hand = load_hand(dtype=torch.float64)
    poses = gs.poses.double()
    poses[:, 9:] = hand.clamp_joints(poses[:, 9:])
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        pre, sq = staged_waypoints(hand, poses, load_object(gs.objects[0].mesh).sdf, PROTOCOL_V3)
    finally:
        torch.set_num_threads(n)
    assert bool((sq[:, 9:] != poses[:, 9:]).any())  # the squeeze closes some finger: the test is not vacuous
    got = {
        name: np.array([next(pt for pt in g["points"] if pt["name"] == name)["positions"] for g in doc["grasps"]])
        for name in ("pregrasp", "squeeze")
    }
    assert np.array_equal(got["pregrasp"], pre[:, 9:].numpy()) and np.array_equal(got["squeeze"], sq[:, 9:].numpy())
    pre_root = np.array([g["points"][0]["root"]["position"] for g in doc["grasps"]])
    assert np.array_equal(pre_root, pre[:, :3].numpy())
    # the judge folds the wrist into the root (rigid_wrist); with wrist angles and rotation the same at every
    # point, the hand past the wrist moves as the judge's does
    for g in doc["grasps"]:
        pts = g["points"]
        assert all(pt["positions"][:2] == pts[0]["positions"][:2] for pt in pts)
        assert all(pt["root"]["quaternion"] == pts[0]["root"]["quaternion"] for pt in pts)
    rot, pos = hand.link_frames(poses)
    frot, fpos = hand.link_frames(fold_wrist(hand, poses))
    past = [i for i, b in enumerate(hand.body_names) if b not in ("robot0:forearm", "robot0:wrist")]
    assert torch.allclose(pos[:, past], fpos[:, past], atol=1e-12) and torch.allclose(rot[:, past], frot[:, past])


def test_the_npz_holds_the_json_s_numbers_and_loads_without_pickle(exported, grasp_file):
    doc, _ = exported
    out = grasp_file.parent / "box_arrays"  # no suffix: written as named, not as box_arrays.npz
    traj = export_trajectories(GraspSet.load(grasp_file), out, "npz")
    with np.load(out, allow_pickle=False) as z:
        assert str(z["format"]) == doc["format"] and str(z["object_mesh"]) == "box.obj"
        assert z["positions"].shape == (3, 3, 24) and z["root_quaternion"].shape == (3, 3, 4)
        assert list(z["point_names"]) == ["pregrasp", "grasp", "squeeze"] and list(z["index"]) == [0, 1, 2]
        assert list(z["joint_names"]) == doc["grasps"][0]["joint_names"]
        for g, grasp in enumerate(doc["grasps"]):
            for p, pt in enumerate(grasp["points"]):
                assert z["positions"][g, p].tolist() == pt["positions"]
                assert z["root_position"][g, p].tolist() == pt["root"]["position"]
                assert z["root_quaternion"][g, p].tolist() == pt["root"]["quaternion"]
                assert z["time_from_start"][p] == pt["time_from_start"]
    assert len(traj) == 3


def test_the_command_refuses_bad_input_in_one_line_before_writing(grasp_file, capsys, tmp_path):
    two = grasp_file.parent / "two.safetensors"
    cases = [
        (["--format", "yaml", "--out", str(tmp_path / "a.json")], "unknown export format 'yaml'"),
        (["--format", "json", "--out", str(grasp_file)], "exists"),
        (["--format", "npz", "--out", str(tmp_path)], "exists"),
        (["--format", "json", "--out", str(tmp_path / "b.json"), "--protocol", "v2"], "staged protocol"),
        (["--format", "dexgraspbench", "--out", str(tmp_path / "c"), "--object", "box"], "--object is for"),
    ]
    for args, says in cases:
        assert main(["export", str(grasp_file), *args]) == 2
        err = capsys.readouterr().err
        assert says in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, (args, err)
    assert main(["export", str(two), "--format", "json", "--out", str(tmp_path / "d.json")]) == 2
    err = capsys.readouterr().err
    assert "2 objects (box, ball)" in err and "--object NAME" in err and len(err.strip().splitlines()) == 1
    assert main(["export", str(two), "--format", "json", "--out", str(tmp_path / "e.json"), "--object", "cup"]) == 2
    assert "no grasps of 'cup'" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing written


def test_one_object_of_a_set_of_several_exports_with_its_grasps_indices(grasp_file, tmp_path):
    two = GraspSet.load(grasp_file.parent / "two.safetensors")
    doc = trajectories(two, object_name="ball").to_json()
    assert [g["index"] for g in doc["grasps"]] == [3] and doc["object"]["name"] == "ball"
    out = tmp_path / "sub" / "ball.json"
    export_trajectories(two, out, "json", object_name="ball")
    assert json.loads(out.read_text())["object"]["mesh"] == "../../" + grasp_file.parent.name + "/ball.obj"


def test_the_replay_plays_two_grasps_prints_its_table_and_writes_results_without_absolute_paths(exported, tmp_path):
    doc, path = exported
    small = json.loads(json.dumps(dict(doc, grasps=doc["grasps"][:2])))
    last = small["grasps"][1]["points"][-1]  # the second brings its own lift: 5 cm up in 0.5 s
    lift = json.loads(json.dumps(last))
    lift.update(name="lift", time_from_start=last["time_from_start"] + 0.5)
    lift["root"]["position"][2] += 0.05
    small["grasps"][1]["points"].append(lift)
    jsonschema.validate(small, schema())
    traj = path.parent / "two_grasps.json"
    traj.write_text(json.dumps(small))
    verdicts = [{"index": 0, "success": True, "reason": "held"}, {"index": 1, "success": False, "reason": "x"}]
    ev = tmp_path / "eval.json"
    ev.write_text(json.dumps({"protocol": "v3", "grasps": verdicts}))
    out = tmp_path / "replay.json"
    cmd = [sys.executable, str(REPO / "bench" / "replay.py"), str(traj), "--eval", str(ev), "--out", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "| ALL" in r.stdout and "agreement with evograsp eval" in r.stdout
    res = json.loads(out.read_text())
    assert [g["index"] for g in res["grasps"]] == [0, 1] and all(isinstance(g["held"], bool) for g in res["grasps"])
    assert res["summary"]["grasps"] == 2 and 0.0 <= res["summary"]["agreement"] <= 1.0
    assert "/" not in json.dumps(res["trajectories"] + res["eval"])  # names, not paths
    assert str(tmp_path) not in out.read_text() and str(REPO) not in out.read_text()
