"""The shake test (evograsp.sim): protocol, free drift, squeeze rule, bad input, determinism, real grasps."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest
import torch
import trimesh

from evograsp.cli import main
from evograsp.data import GraspSet, ObjectRef, load_dataset
from evograsp.errors import InputError
from evograsp.hand import load_hand
from evograsp.objects import object_from_mesh
from evograsp.pose import make_pose
from evograsp.sim import PROTOCOL_V1, PROTOCOL_V1_STRICT, Protocol, evaluate_object, evaluate_set, get_protocol
from evograsp.sim.squeeze import squeeze_targets

REAL_OBJECTS = ("contactdb+cylinder_medium", "ycb+baseball")  # cheap to decompose and to build an SDF of


def far_poses(n: int, distance: float = 0.5) -> torch.Tensor:
    """Open hands ``distance`` away from the origin: they never touch a small object."""
    t = torch.tensor([[distance, 0.0, 0.0]]).repeat(n, 1)
    return make_pose(t, torch.eye(3).repeat(n, 1, 1), torch.zeros(n, 24))


@pytest.fixture(scope="module")
def box():
    return object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.04)), "box")


@pytest.fixture(scope="module")
def real(multidex_root):
    """12 MultiDex test grasps of each of two objects."""
    g = load_dataset("multidex", multidex_root, split="test", limit=12)
    keep = torch.cat([g.indices_of([o.name for o in g.objects].index(n)) for n in REAL_OBJECTS])
    return g.subset(keep)


def test_protocol_is_frozen_and_versioned():
    assert PROTOCOL_V1.version == "v1" and get_protocol("v1") is PROTOCOL_V1
    assert get_protocol("v1-strict") is PROTOCOL_V1_STRICT
    assert math.isclose(PROTOCOL_V1.acceleration, 0.5)  # 500 N/m³ on 1000 kg/m³
    with pytest.raises(dataclasses.FrozenInstanceError):
        PROTOCOL_V1.timestep = 0.001  # type: ignore[misc]
    with pytest.raises(InputError, match="unknown protocol"):
        get_protocol("v0")
    with pytest.raises(InputError, match="timestep"):
        Protocol(version="x", timestep=0.1)
    strict = PROTOCOL_V1_STRICT
    assert strict.reset_per_direction and strict.max_rotation and strict.fixed_mass and strict.acceleration > 1


def test_free_object_drifts_36_7_mm(box):
    """An object the hand does not touch drifts ≈ 36.7 mm in the first push (the anchors' figure)."""
    res = evaluate_object(box, far_poses(1), protocol=PROTOCOL_V1, workers=1, progress=False)
    p = PROTOCOL_V1
    a, c, T = p.acceleration, p.linear_damping, p.push_duration
    analytic = 1e3 * a / c * (T - (1 - math.exp(-c * T)) / c)
    assert abs(analytic - 36.7) < 0.05
    assert abs(res.displacement_mm[0, 0] - 36.7) < 1.0
    assert (res.displacement_mm[0] > 20).all()  # and it fails every later direction too
    assert not res.suc1[0] and not res.suc6[0] and res.valid[0]
    assert res.contacts[0] == 0 and res.squeeze_drift_mm[0] < 1e-6


def test_squeeze_moves_only_near_finger_joints(box):
    hand = load_hand(dtype=torch.float64)
    far = far_poses(1).double()
    assert torch.equal(squeeze_targets(hand, far, box.sdf, 0.5, 0.005), far[:, 9:])
    # palm 1 cm from the box's +z face, fingers pointing along +x over the face
    rot = torch.tensor([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]], dtype=torch.float64)
    palm = rot @ torch.tensor([0.0, 0.0, 0.29], dtype=torch.float64)
    t = torch.tensor([0.0, 0.0, 0.02 + 0.0111 + 0.003], dtype=torch.float64) - palm
    pose = make_pose(t[None], rot[None], torch.zeros(1, 24, dtype=torch.float64))
    target = squeeze_targets(hand, pose, box.sdf, 0.5, 0.05)
    moved = (target - pose[:, 9:]).abs()[0]
    assert moved[:2].eq(0).all()  # wrist never squeezes
    assert moved[2:].gt(0).any()
    assert ((moved == 0) | (moved <= 0.5 + 1e-12)).all()
    assert (target >= hand.joint_lower).all() and (target <= hand.joint_upper).all()


@pytest.mark.slow
def test_bad_input_is_reported_not_fatal(box, tmp_path, monkeypatch):
    mesh = tmp_path / "box.stl"
    box.mesh.export(mesh)
    poses = far_poses(3)
    poses[1, 5] = float("nan")
    poses[2, 9 + 4] = 3.0  # FFJ2 far above its 1.571 limit
    missing = far_poses(1)
    grasps = GraspSet(
        torch.cat([poses, missing]),
        torch.tensor([0, 0, 0, 1]),
        [ObjectRef("box", str(mesh)), ObjectRef("gone", str(tmp_path / "gone.stl"))],
    )
    res = evaluate_set(grasps, workers=1, progress=False)
    b, gone = res.objects["box"], res.objects["gone"]
    assert b.valid.tolist() == [True, False, True] and not b.suc1.any()
    assert np.isnan(b.pen_mm[1]) and np.isnan(b.displacement_mm[1]).all()
    assert b.limit_violation_rad[2] == pytest.approx(3.0 - 1.571, abs=1e-3) and b.clamped.tolist() == [
        False,
        False,
        True,
    ]
    assert b.joints[2, 4] == pytest.approx(1.571)
    assert np.isfinite(b.displacement_mm[[0, 2]]).all()  # the others were simulated
    assert "not found" in gone.error and not gone.suc1.any()
    s = res.summary()
    assert s["num_grasps"] == 4 and s["num_invalid"] == 1 and s["num_clamped"] == 1 and "gone" in s["errors"]
    with pytest.raises(InputError, match="not found"):
        evaluate_object(ObjectRef("gone", str(tmp_path / "gone.stl")), missing, workers=1, progress=False)

    # a mesh whose decomposition fails, and one MuJoCo cannot compile: reported per object
    def fail(_mesh):
        raise InputError("convex decomposition failed: test")

    monkeypatch.setattr("evograsp.objects.object.convex_decomposition", fail)
    lumpy = object_from_mesh(trimesh.creation.icosphere(2, 0.03), "lumpy")
    flat = object_from_mesh(trimesh.creation.box((0.05, 0.05, 0.01)), "flat")
    flat._parts = [
        (np.array([[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0], [0.05, 0.05, 0]], float), np.array([[0, 1, 2], [1, 3, 2]]))
    ]
    for obj, msg in ((lumpy, "decomposition failed"), (flat, "cannot build the simulation")):
        with pytest.raises(InputError, match=msg):
            evaluate_object(obj, far_poses(1), workers=1, progress=False)


def _moved_away(g: GraspSet, distance: float) -> torch.Tensor:
    """Each hand moved ``distance`` away from its object, along object centre → palm."""
    hand = load_hand()
    _, pos = hand.link_frames(g.poses)
    palm = pos[:, hand.body_names.index("robot0:palm")]
    centres = torch.stack(
        [
            torch.tensor(np.array(trimesh.load(g.objects[i].mesh).bounding_box.centroid), dtype=torch.float32)
            for i in g.object_index.tolist()
        ]
    )
    away = torch.nn.functional.normalize(palm - centres, dim=1)
    out = g.poses.clone()
    out[:, :3] += distance * away
    return out


def _moved_in(g: GraspSet, distance: float) -> torch.Tensor:
    """Each hand moved ``distance`` along forearm root → object centre (into the object)."""
    centres = torch.stack(
        [
            torch.tensor(np.array(trimesh.load(g.objects[i].mesh).bounding_box.centroid), dtype=torch.float32)
            for i in g.object_index.tolist()
        ]
    )
    out = g.poses.clone()
    out[:, :3] += distance * torch.nn.functional.normalize(centres - out[:, :3], dim=1)
    return out


@pytest.mark.slow
@pytest.mark.shared
@pytest.mark.parametrize("protocol", ["v1", "v2"])
def test_real_grasps_pass_and_broken_ones_fail(real, protocol):
    """Ground truth mostly holds; moved 5 cm away or with the fingers opened, ≥ 95 % fail Suc.6;
    under v2 also the hand moved 2 cm into the object (v1 passes most of those: the bug v2 fixes).

    The variants run as one set (one pool of workers), each object listed once per variant."""
    opened = real.poses.clone()
    opened[:, 11:] = 0.0  # every finger joint (wrist kept)
    variants = {"gt": real.poses, "away": _moved_away(real, 0.05), "open": opened}
    if protocol == "v2":
        variants["in"] = _moved_in(real, 0.02)
    k = len(real.objects)
    objects = [dataclasses.replace(o, name=f"{v}:{o.name}") for v in variants for o in real.objects]
    index = torch.cat([real.object_index + i * k for i in range(len(variants))])
    both = GraspSet(torch.cat(list(variants.values())), index, objects)
    res = evaluate_set(both, protocol=protocol, workers=2, progress=False)
    for v in variants:
        part = [r for n, r in res.objects.items() if n.startswith(f"{v}:")]
        suc6 = np.concatenate([r.suc6 for r in part])
        assert len(suc6) == 24 and not any(r.unstable.any() or r.error for r in part)
        if v == "gt":
            assert suc6.mean() >= 0.75, suc6
            pen = np.concatenate([r.pen_mm for r in part])
            assert 0.5 < pen.mean() < 8.0  # MultiDex penetrates its meshes by a few mm
            assert np.concatenate([r.contacts for r in part]).mean() >= 2
        else:  # 24 grasps: a bound with room for one or two lucky copies of the calibration's rates
            assert suc6.mean() <= (0.15 if v == "in" else 0.05), (v, suc6)


@pytest.mark.slow
@pytest.mark.shared
def test_real_dexgraspnet_grasps_pass_v2(dexgraspnet_root):
    """DexGraspNet's light-touch grasps hold under v2 (v1's position squeeze shoved most of them away)."""
    g = load_dataset("dexgraspnet", dexgraspnet_root, limit=12)
    g = g.subset(g.indices_of(2))  # one scale (0.1; each scale costs a convex decomposition of its own)
    res = evaluate_set(g, protocol="v2", workers=2, progress=False)
    suc6 = np.concatenate([r.suc6 for r in res.objects.values()])
    assert len(suc6) == 12 and suc6.mean() >= 0.7, suc6
    assert res.summary()["admissible"] >= 0.9


@pytest.mark.slow
@pytest.mark.shared
def test_deterministic_across_processes_and_workers(real, tmp_path):
    """Two separate processes, one serial and one with 2 worker processes: identical verdicts and bits."""
    path = tmp_path / "g.safetensors"
    real.subset(torch.arange(0, 24, 6)).save(path)
    script = (
        "import hashlib, sys, numpy as np\n"
        "from evograsp.data import GraspSet\nfrom evograsp.sim import evaluate_set\n"
        "if __name__ == '__main__':\n"
        "    r = evaluate_set(GraspSet.load(sys.argv[1]), workers=int(sys.argv[2]), progress=False)\n"
        "    h = hashlib.sha256()\n"
        "    for o in r.objects.values():\n"
        "        for a in (o.directions, o.displacement_mm, o.rotation_deg, o.squeeze_drift_mm, o.approach_drift_mm,\n"
        "                  o.contacts, o.pen_mm, o.pregrasp_pen_mm):\n"
        "            h.update(np.ascontiguousarray(a).tobytes())\n"
        "    print(h.hexdigest(), int(sum(o.suc6.sum() for o in r.objects.values())))\n"
    )
    outs = [
        subprocess.run([sys.executable, "-c", script, str(path), w], capture_output=True, text=True, check=True).stdout
        for w in ("1", "2")
    ]
    assert outs[0] == outs[1] and len(outs[0].split()[0]) == 64


def test_eval_cli_writes_json(box, tmp_path):
    mesh = tmp_path / "box.stl"
    box.mesh.export(mesh)
    f = tmp_path / "g.safetensors"
    GraspSet(far_poses(2), torch.zeros(2), [ObjectRef("box", str(mesh))]).save(f)
    out = tmp_path / "r.json"
    assert main(["eval", str(f), "--json", str(out), "--workers", "1"]) == 0
    res = json.loads(out.read_text())
    for key in (
        "protocol",
        "num_grasps",
        "suc6",
        "suc1",
        "pen_mm",
        "diversity",
        "grasps_per_s",
        "objects",
        "directions",
    ):
        assert key in res
    assert res["protocol"] == "v3" and res["num_grasps"] == 2 and res["suc6"] == 0.0  # the default
    for key in ("suc6_ungated", "admissible", "approach_drift_mm", "max_penetration_mm", "pen_median_mm"):
        assert key in res  # what v2 adds
    for key in ("protocol", "num_grasps", "suc6", "suc1", "pen_mm", "diversity", "grasps_per_s"):
        assert key in res["objects"]["box"]
    assert main(["eval"]) == 2
    assert main(["eval", str(f), "--format", "multidex", "--root", str(tmp_path)]) == 2
    assert main(["eval", str(f), "--protocol", "v9"]) == 2


@pytest.mark.slow
def test_ray_backend_matches_serial(box):
    pytest.importorskip("ray")
    poses = far_poses(2, 0.3)
    serial = evaluate_object(box, poses, workers=1, progress=False)
    remote = evaluate_object(box, poses, workers=1, progress=False, backend="ray")
    assert np.array_equal(serial.displacement_mm, remote.displacement_mm)
    assert np.array_equal(serial.directions, remote.directions)
