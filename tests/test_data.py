"""Grasp data: the canonical file, the three loaders, the hand conventions (URDF vs canonical), safety
at the boundary, and the acceptance numbers on the real data."""

from __future__ import annotations

import json
import os
import pickle
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh
from safetensors.torch import save_file
from scipy.spatial.transform import Rotation

from evograsp.data import GraspSet, ObjectRef, load_dataset
from evograsp.data.check import check_grasps
from evograsp.data.conventions import URDF_JOINT_SIGN, urdf_to_canonical
from evograsp.data.dexgraspnet import FINGER_JOINTS, read_npy
from evograsp.data.safe_torch import load_pt
from evograsp.data.splits import MULTIDEX_TEST
from evograsp.errors import InputError
from evograsp.hand import load_hand
from evograsp.hand.assets import canonical_hand_xml
from evograsp.pose import JOINT_NAMES, make_pose, random_rotations, rot6d_to_matrix, split_pose
from urdf_reference import UrdfChain

SIGN = URDF_JOINT_SIGN.double().numpy()
FINGER_LINKS = [f"{f}{part}" for f in ("ff", "mf", "rf", "lf") for part in ("knuckle", "proximal", "middle", "distal")]
THUMB_LINKS = ["thbase", "thproximal", "thhub", "thmiddle", "thdistal"]
COMPARED_LINKS = ["wrist", "palm", *FINGER_LINKS, *THUMB_LINKS]
TIPS = ("ff", "mf", "rf", "lf", "th")


@pytest.fixture(scope="module")
def hand64():
    return load_hand(dtype=torch.float64)


@pytest.fixture(scope="module")
def chain(urdf_path):
    c = UrdfChain(urdf_path)
    assert c.joint_names == JOINT_NAMES  # the URDF's revolute joints are the canonical order
    return c


def one_line(e: pytest.ExceptionInfo) -> str:
    msg = str(e.value)
    assert msg and "\n" not in msg
    return msg


# --- the hand conventions: URDF FK vs canonical FK -------------------------------------------------------


def canonical_limits_in_both(chain, hand):
    """Canonical joint limits that both the MJCF and the URDF (sign-mapped) allow."""
    lo_u = np.where(SIGN > 0, chain.lower, -chain.upper)
    hi_u = np.where(SIGN > 0, chain.upper, -chain.lower)
    return np.maximum(lo_u, hand.joint_lower.numpy()), np.minimum(hi_u, hand.joint_upper.numpy())


def link_errors(chain, hand, urdf_rot, urdf_pos, q_urdf, canonical_pose) -> dict[str, np.ndarray]:
    """Per compared link (and fingertip), the distance (B,) between URDF and canonical origins."""
    ref = chain.link_frames(urdf_rot, urdf_pos, {n: q_urdf[:, i] for i, n in enumerate(JOINT_NAMES)})
    rot, pos = (x.numpy() for x in hand.link_frames(canonical_pose))
    names = hand.body_names
    out = {
        link: np.linalg.norm(pos[:, names.index(f"robot0:{link}")] - ref[link][1], axis=-1) for link in COMPARED_LINKS
    }
    model = _mj_model()
    for f in TIPS:  # MJCF fingertip sites vs URDF tip links
        site = model.site(f"robot0:S_{f}tip")
        b = names.index(model.body(model.site_bodyid[site.id]).name)
        tip = pos[:, b] + rot[:, b] @ model.site_pos[site.id]
        out[f"{f}tip"] = np.linalg.norm(tip - ref[f"{f}tip"][1], axis=-1)
    return out


def _mj_model():
    import mujoco

    return mujoco.MjModel.from_xml_string(canonical_hand_xml(visual_meshes=False))


@pytest.mark.shared
def test_urdf_matches_canonical_on_random_configurations(chain, hand64):
    lo, hi = canonical_limits_in_both(chain, hand64)
    rng = np.random.default_rng(0)
    n = 500
    q_c = lo + (hi - lo) * rng.random((n, 24))
    q_u = q_c * SIGN
    rot = random_rotations(n, torch.Generator().manual_seed(0), dtype=torch.float64)
    trans = torch.tensor(rng.normal(size=(n, 3)) * 0.2)
    r, t, q = urdf_to_canonical(rot, trans, torch.tensor(q_u))
    assert np.allclose(q.numpy(), q_c)
    err = link_errors(chain, hand64, rot.numpy(), trans.numpy(), q_u, make_pose(t, r, q))
    worst = {k: v.max() for k, v in err.items()}
    assert max(worst.values()) < 2e-3, worst
    # Only the little finger (the URDF places LFJ5 differently, ≈1.8 mm) and the thumb base (0.5 mm) differ.
    exact = [k for k in worst if not k.startswith(("lf", "th"))]
    assert max(worst[k] for k in exact) < 1e-6, worst


@pytest.mark.shared
def test_a_wrong_sign_or_offset_is_caught(chain, hand64):
    """The comparison can fail: no sign flip on THJ2, or no root offset, moves links by centimetres."""
    lo, hi = canonical_limits_in_both(chain, hand64)
    rng = np.random.default_rng(1)
    q_c = lo + (hi - lo) * rng.random((50, 24))
    q_u = q_c * SIGN
    eye, zero = np.tile(np.eye(3), (50, 1, 1)), np.zeros((50, 3))
    r, t, q = urdf_to_canonical(torch.tensor(eye), torch.tensor(zero), torch.tensor(q_u))
    unflipped = q.clone()
    unflipped[:, JOINT_NAMES.index("THJ2")] *= -1
    err = link_errors(chain, hand64, eye, zero, q_u, make_pose(t, r, unflipped))
    assert err["thtip"].max() > 5e-3
    err = link_errors(chain, hand64, eye, zero, q_u, make_pose(torch.tensor(zero), r, q))
    assert err["palm"].min() > 0.04


def multidex_raw(root: Path, names) -> dict[str, list]:
    data = load_pt(root / "shadowhand" / "testnewfilter_shadowhand_downsample.pt")
    rows = defaultdict(list)
    for qpos, rot, name, _ in data["metadata"]:
        if name in names:
            rows[name].append((qpos.double(), rot.double()))
    return rows


@pytest.mark.shared
def test_urdf_matches_canonical_on_real_multidex_grasps(multidex_root, chain, hand64):
    """Each real grasp's URDF links (in the object frame) against the loader's canonical pose."""
    grasps = load_dataset("multidex", multidex_root, split="test")
    raw = multidex_raw(multidex_root, MULTIDEX_TEST)
    lo, hi = hand64.joint_lower.numpy(), hand64.joint_upper.numpy()
    worst: dict[str, float] = defaultdict(float)
    for k, ref in enumerate(grasps.objects):
        rows = raw[ref.name]
        qpos = torch.stack([q for q, _ in rows]).numpy()
        obj_rot = torch.stack([r for _, r in rows]).numpy()
        # the object frame: hand rotation R^T rot6d(qpos), translation R^T t
        rot_u = obj_rot.transpose(0, 2, 1) @ rot6d_to_matrix(torch.tensor(qpos[:, 3:9])).numpy()
        pos_u = np.einsum("bji,bj->bi", obj_rot, qpos[:, :3])
        # the loader clamps to the (narrower) MJCF limits: feed the URDF the same angles
        q_u = np.clip(qpos[:, 9:] * SIGN, lo, hi) * SIGN
        err = link_errors(chain, hand64, rot_u, pos_u, q_u, grasps.poses[grasps.indices_of(k)].double())
        for link, e in err.items():
            worst[link] = max(worst[link], float(e.max()))
    assert max(worst.values()) < 2e-3, dict(worst)


# --- MultiDex ----------------------------------------------------------------------------------------


@pytest.mark.shared
def test_multidex_test_split(multidex_root, hand64):
    g = load_dataset("multidex", multidex_root, split="test")
    assert len(g) == 1377 and [o.name for o in g.objects] == sorted(MULTIDEX_TEST)
    assert g.counts() == [len(v) for _, v in sorted(multidex_raw(multidex_root, MULTIDEX_TEST).items())]
    assert all(Path(o.mesh).is_file() and o.scale == 1.0 for o in g.objects)
    _, rot, q = split_pose(g.poses.double())
    assert torch.allclose(rot.transpose(1, 2) @ rot, torch.eye(3, dtype=torch.float64).expand_as(rot), atol=1e-5)
    assert (q >= hand64.joint_lower - 1e-6).all() and (q <= hand64.joint_upper + 1e-6).all()
    viol = g.extras["limit_violation"]
    assert viol.shape == (1377,) and 0.0 < viol.max() < 0.1  # the URDF's wider limits, by < 0.1 rad
    assert g.info["source"] == "multidex" and g.info["split"] == "test"


@pytest.mark.shared
def test_multidex_train_and_all_splits(multidex_root):
    counts = load_pt(multidex_root / "shadowhand" / "testnewfilter_shadowhand_downsample.pt")["info"]["num_per_object"]
    no_mesh = {"contactdb+banana", "contactdb+stanford_bunny"}  # meshes not carried in ../shared
    train = load_dataset("multidex", multidex_root, split="train")
    assert {o.name for o in train.objects} == set(counts) - set(MULTIDEX_TEST) - no_mesh
    assert set(train.info["skipped_objects"]) == no_mesh
    assert len(train) == sum(v for k, v in counts.items() if k not in MULTIDEX_TEST and k not in no_mesh)
    everything = load_dataset("multidex", multidex_root, split="all", limit=2)
    assert len(everything.objects) == 52 and max(everything.counts()) == 2


def test_multidex_refuses_malformed_tuples(tmp_path):
    (tmp_path / "shadowhand").mkdir()
    ok = (torch.zeros(33), torch.eye(3), "ycb+pear", "shadowhand")
    for bad, words in [
        ((torch.zeros(30), torch.eye(3), "ycb+pear", "shadowhand"), "qpos (30,)"),
        ((torch.zeros(33),), "is not a (qpos, R, object_name, robot) tuple"),
    ]:
        torch.save({"info": {}, "metadata": [ok, bad]}, tmp_path / "shadowhand" / "grasps.pt")
        with pytest.raises(InputError) as e:
            load_dataset("multidex", tmp_path)
        assert words in one_line(e) and "metadata[1]" in str(e.value)


# --- DexGraspNet, raw layout -------------------------------------------------------------------------


@pytest.mark.shared
def test_dexgraspnet_sample(dexgraspnet_root, hand64):
    """The canonical palm frame is the DexGraspNet root: WRJT translation and static-xyz Euler WRJR."""
    g = load_dataset("dexgraspnet", dexgraspnet_root)
    assert len(g) == 246 and len(g.objects) == 5
    assert sorted(o.scale for o in g.objects) == [0.06, 0.08, 0.1, 0.12, 0.15]
    raw = read_npy(next((dexgraspnet_root / "dataset").glob("*.npy"))).reshape(-1)
    by_scale = defaultdict(list)
    for item in raw:
        by_scale[round(float(item["scale"]), 6)].append(item["qpos"])
    rot, pos = hand64.link_frames(g.poses.double())
    palm = hand64.body_names.index("robot0:palm")
    for k, ref in enumerate(g.objects):
        idx = g.indices_of(k)
        qpos = by_scale[ref.scale]
        t = np.array([[d[n] for n in ("WRJTx", "WRJTy", "WRJTz")] for d in qpos])
        r = Rotation.from_euler("xyz", [[d[n] for n in ("WRJRx", "WRJRy", "WRJRz")] for d in qpos]).as_matrix()
        assert np.abs(pos[idx, palm].numpy() - t).max() < 1e-6
        assert np.abs(rot[idx, palm].numpy() - r).max() < 1e-6
        joints = np.array([[d[n] for n in FINGER_JOINTS] for d in qpos])
        clamped = np.clip(joints, hand64.joint_lower[2:].numpy(), hand64.joint_upper[2:].numpy())
        assert np.abs(g.poses[idx, 11:].double().numpy() - clamped).max() < 1e-6
        assert np.allclose(
            g.extras["limit_violation"][idx].double().numpy(), np.abs(joints - clamped).max(1), atol=1e-6
        )
    assert (g.poses[:, 9:11] == 0).all()  # no wrist in DexGraspNet
    assert 0.1 < g.extras["limit_violation"].max() < 0.6


class _Evil:
    """Unpickling this runs ``os.mkdir(marker)``: the classic pickle exploit."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.mkdir, (str(self.marker),))


def dgn_qpos(**override) -> dict:
    q = dict.fromkeys(("WRJTx", "WRJTy", "WRJTz", "WRJRx", "WRJRy", "WRJRz"), 0.0)
    q.update(dict.fromkeys(FINGER_JOINTS, 0.1))
    q["WRJTz"] = 0.15
    q.update(override)
    return q


def write_dgn(root: Path, items, mesh=True) -> Path:
    (root / "dataset").mkdir(parents=True, exist_ok=True)
    arr = np.empty(len(items), dtype=object)
    for i, it in enumerate(items):
        arr[i] = it
    np.save(root / "dataset" / "obj.npy", arr, allow_pickle=True)
    if mesh:
        (root / "meshdata" / "obj" / "coacd").mkdir(parents=True, exist_ok=True)
        trimesh.creation.box((1.0, 0.6, 0.4)).export(root / "meshdata" / "obj" / "coacd" / "decomposed.obj")
    return root / "dataset" / "obj.npy"


def test_dexgraspnet_unpickler_refuses_a_malicious_class(tmp_path):
    marker = tmp_path / "pwned"
    path = write_dgn(tmp_path, [{"qpos": dgn_qpos(), "scale": 0.1, "payload": _Evil(marker)}])
    with pytest.raises(InputError) as e:
        load_dataset("dexgraspnet", tmp_path)
    assert "refused to unpickle" in one_line(e) and "mkdir" in str(e.value)
    assert not marker.exists()
    # the same file does run the payload under a plain np.load: the test exercises a real exploit
    np.load(path, allow_pickle=True)
    assert marker.exists()


def test_dexgraspnet_validates_what_comes_out(tmp_path):
    write_dgn(tmp_path / "ok", [{"qpos": dgn_qpos(), "scale": 0.1}, {"qpos": dgn_qpos(WRJTx=0.01), "scale": 0.1}])
    g = load_dataset("dexgraspnet", tmp_path / "ok")
    assert len(g) == 2 and g.objects[0].name == "obj@0.1"
    cases = {
        "missing": [{"qpos": {k: v for k, v in dgn_qpos().items() if k != "robot0:FFJ3"}, "scale": 0.1}],
        "nan": [{"qpos": dgn_qpos(WRJRx=float("nan")), "scale": 0.1}],
        "scale": [{"qpos": dgn_qpos(), "scale": -1.0}],
        "notdict": [[1.0, 2.0]],
    }
    for name, items in cases.items():
        write_dgn(tmp_path / name, items)
        with pytest.raises(InputError):
            load_dataset("dexgraspnet", tmp_path / name)
    (tmp_path / "plain" / "dataset").mkdir(parents=True)
    np.save(tmp_path / "plain" / "dataset" / "x.npy", np.zeros((3, 4)))
    with pytest.raises(InputError, match="object array"):
        read_npy(tmp_path / "plain" / "dataset" / "x.npy")
    (tmp_path / "no_grasps").mkdir()
    with pytest.raises(InputError, match="no DexGraspNet grasp files"):
        load_dataset("dexgraspnet", tmp_path / "no_grasps")
    write_dgn(tmp_path / "nomesh", [{"qpos": dgn_qpos(), "scale": 0.1}], mesh=False)
    with pytest.raises(InputError, match="no DexGraspNet grasps with meshes"):
        load_dataset("dexgraspnet", tmp_path / "nomesh")


# --- DexGrasp-Anything .pt ---------------------------------------------------------------------------

DGA_OBJECTS = {
    "box_a": ("test", (0.5, 0.4, 0.3)),
    "box_b": ("test", (0.4, 0.4, 0.6)),
    "box_c": ("train", (0.6, 0.3, 0.3)),
}


def canonical_poses(hand, n: int, seed: int) -> torch.Tensor:
    """Random canonical poses with joints inside both the MJCF's and the URDF's limits."""
    g = torch.Generator().manual_seed(seed)
    rot = random_rotations(n, g, dtype=torch.float64)
    trans = torch.randn(n, 3, generator=g, dtype=torch.float64) * 0.1
    lo, hi = hand.joint_lower, hand.joint_upper
    q = lo + torch.rand(n, 24, generator=g, dtype=torch.float64) * (hi - lo)
    q[:, 21] = q[:, 21].clamp(-0.2, 0.2)  # THJ3: the URDF's ±0.262 is wider, the MJCF's ±0.209 binds
    return make_pose(trans, rot, q)


def to_dga(hand, chain, pose: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Canonical poses → DGA (translations, rotations, joint_positions), derived without conventions.py:
    the URDF root is placed so that its wrist joint coincides with ours (found by FK of both hands),
    and DGA composes Y = a(x + b): rotations a = R, translations b = aᵀ · (URDF root)."""
    t, rot, q = split_pose(pose)
    q_u = (q * torch.tensor(SIGN)).numpy()
    eye, zero = np.tile(np.eye(3), (len(q), 1, 1)), np.zeros((len(q), 3))
    wrist_u = chain.link_frames(eye, zero, {n: q_u[:, i] for i, n in enumerate(JOINT_NAMES)})["wrist"][1]
    ident = make_pose(torch.zeros(len(q), 3, dtype=torch.float64), torch.tensor(eye), q)
    wrist_c = hand.link_frames(ident)[1][:, hand.body_names.index("robot0:wrist")].numpy()
    root_u = t + (rot @ torch.tensor(wrist_c - wrist_u)[..., None])[..., 0]
    b = (rot.transpose(1, 2) @ root_u[..., None])[..., 0]
    return b, rot, torch.tensor(q_u)


def write_dga(
    root: Path, hand, chain, per_object: int = 4, split_file: bool = True, extra=None
) -> dict[str, torch.Tensor]:
    root.mkdir(parents=True, exist_ok=True)
    (root / "meshes").mkdir(exist_ok=True)
    metadata, truth = [], {}
    for k, (name, (_, size)) in enumerate(DGA_OBJECTS.items()):
        trimesh.creation.box(size).export(root / "meshes" / f"{name}.stl")
        pose = canonical_poses(hand, per_object, seed=k)
        b, a, q_u = to_dga(hand, chain, pose)
        truth[name] = pose
        for i in range(per_object):
            metadata.append(
                {
                    "translations": b[i].float(),
                    "rotations": a[i].float(),
                    "joint_positions": q_u[i].float(),
                    "scale": 0.1,
                    "object_name": name,
                }
            )
    metadata.append(
        {
            "translations": torch.zeros(3),
            "rotations": torch.eye(3),
            "joint_positions": torch.zeros(24),
            "scale": 0.1,
            "object_name": "no_mesh",
        }
    )
    metadata += extra or []
    counts = defaultdict(int)
    for m in metadata:
        counts[m["object_name"]] += 1
    torch.save(
        {"info": {"num_per_object": dict(counts), "num_total": len(metadata)}, "metadata": metadata},
        root / "dga_shadowhand.pt",
    )
    if split_file:
        split = {
            "_test_split": [n for n, (s, _) in DGA_OBJECTS.items() if s == "test"] + ["no_mesh"],
            "_train_split": [n for n, (s, _) in DGA_OBJECTS.items() if s == "train"],
        }
        (root / "grasp.json").write_text(json.dumps(split))
    return truth


@pytest.mark.shared
def test_dga_round_trip_to_the_same_canonical_pose(tmp_path, hand64, chain):
    truth = write_dga(tmp_path, hand64, chain)
    g = load_dataset("dga", tmp_path)
    assert [o.name for o in g.objects] == sorted(DGA_OBJECTS) and g.info["skipped_objects"] == ["no_mesh"]
    assert all(o.scale == pytest.approx(0.1) and Path(o.mesh).name == f"{o.name}.stl" for o in g.objects)
    for k, ref in enumerate(g.objects):
        got = g.poses[g.indices_of(k)].double()
        want = truth[ref.name]
        assert torch.allclose(got[:, :3], want[:, :3], atol=1e-6)
        assert torch.allclose(rot6d_to_matrix(got[:, 3:9]), rot6d_to_matrix(want[:, 3:9]), atol=1e-6)
        assert torch.allclose(got[:, 9:], want[:, 9:], atol=1e-6)
        # and so the whole hand is where it was
        assert (hand64.surface_points(got) - hand64.surface_points(want)).abs().max() < 1e-5
    assert g.extras["limit_violation"].max() < 1e-6


@pytest.mark.shared
def test_dga_splits(tmp_path, hand64, chain):
    write_dga(tmp_path, hand64, chain, per_object=2)
    test = load_dataset("dga", tmp_path, split="test")
    train = load_dataset("dga", tmp_path, split="train")
    assert [o.name for o in test.objects] == ["box_a", "box_b"] and [o.name for o in train.objects] == ["box_c"]
    (tmp_path / "grasp.json").unlink()
    with pytest.raises(InputError, match="no split information"):
        load_dataset("dga", tmp_path, split="test")
    assert len(load_dataset("dga", tmp_path, split="all", limit=1)) == 3


@pytest.mark.shared
def test_dga_refuses_a_grasp_array_of_the_wrong_shape(tmp_path, hand64, chain):
    bad = {
        "translations": torch.zeros(3),
        "rotations": torch.eye(3),
        "joint_positions": torch.zeros(22),
        "scale": 0.1,
        "object_name": "box_a",
    }
    write_dga(tmp_path, hand64, chain, per_object=1, extra=[bad])
    with pytest.raises(InputError) as e:
        load_dataset("dga", tmp_path)
    assert "'joint_positions' has shape (22,), expected (24,)" in one_line(e)


def test_pt_with_a_pickled_object_is_refused_without_side_effect(tmp_path):
    marker = tmp_path / "pwned"
    root = tmp_path / "dga"
    root.mkdir()
    torch.save({"info": {}, "metadata": [_Evil(marker)]}, root / "evil.pt")
    with pytest.raises(InputError) as e:
        load_dataset("dga", root)
    assert "refused to load" in one_line(e) and "mkdir" in str(e.value)  # names what it refused
    assert not marker.exists()
    torch.load(root / "evil.pt", weights_only=False)  # the payload is real
    assert marker.exists()


def test_dga_layout_errors(tmp_path):
    (tmp_path / "a.pt").write_bytes(b"not a torch file")
    with pytest.raises(InputError, match="not a readable torch file"):
        load_dataset("dga", tmp_path)
    (tmp_path / "b.pt").write_bytes(b"")
    with pytest.raises(InputError, match="exactly one"):
        load_dataset("dga", tmp_path)
    (tmp_path / "a.pt").unlink(), (tmp_path / "b.pt").unlink()
    torch.save([1, 2, 3], tmp_path / "c.pt")
    with pytest.raises(InputError, match="'metadata' list"):
        load_dataset("dga", tmp_path)


def test_load_dataset_argument_errors(tmp_path):
    with pytest.raises(InputError, match="unknown dataset format"):
        load_dataset("mano", tmp_path)
    with pytest.raises(InputError, match="unknown split"):
        load_dataset("dga", tmp_path, split="val")
    with pytest.raises(InputError, match="data root not found"):
        load_dataset("dga", tmp_path / "missing")
    with pytest.raises(InputError, match="no MultiDex annotation"):
        load_dataset("multidex", tmp_path)


# --- the canonical grasp file -------------------------------------------------------------------------


def small_set(n=6) -> GraspSet:
    hand = load_hand(dtype=torch.float64)
    poses = canonical_poses(hand, n, seed=7)
    objs = [ObjectRef("a", "/abs/a.stl", 1.0), ObjectRef("b", "meshes/b.obj", 0.08)]
    return GraspSet(
        poses,
        torch.tensor([0, 1] * (n // 2)),
        objs,
        {"limit_violation": torch.rand(n), "label": torch.arange(n)},
        {"source": "test", "n": n},
    )


def test_grasp_file_round_trip(tmp_path):
    g = small_set()
    path = g.save(tmp_path / "grasps.safetensors")
    h = GraspSet.load(path)
    assert torch.equal(h.poses, g.poses) and h.poses.dtype == torch.float32
    assert torch.equal(h.object_index, g.object_index)
    assert h.extras.keys() == g.extras.keys() and all(torch.equal(h.extras[k], g.extras[k]) for k in g.extras)
    assert h.info == g.info
    assert h.objects[0] == g.objects[0]
    assert (
        h.objects[1].mesh == str(tmp_path / "meshes" / "b.obj") and h.objects[1].scale == 0.08
    )  # relative to the file
    sub = h.subset(torch.tensor([1, 3]))
    assert len(sub) == 2 and sub.counts() == [0, 2]


def test_grasp_set_refuses_wrong_shapes():
    objs = [ObjectRef("a", "a.stl")]
    with pytest.raises(InputError, match=r"\(N, 33\)"):
        GraspSet(torch.zeros(4, 32), torch.zeros(4, dtype=torch.long), objs)
    with pytest.raises(InputError, match="object_index"):
        GraspSet(torch.zeros(4, 33), torch.zeros(3, dtype=torch.long), objs)
    with pytest.raises(InputError, match="outside"):
        GraspSet(torch.zeros(4, 33), torch.ones(4, dtype=torch.long), objs)
    with pytest.raises(InputError, match="extra 'x'"):
        GraspSet(torch.zeros(4, 33), torch.zeros(4, dtype=torch.long), objs, {"x": torch.zeros(5)})


def test_grasp_file_with_wrong_shapes_or_foreign_content_is_refused(tmp_path):
    meta = {
        "format": "evograsp.grasps",
        "version": 1,
        "joint_names": list(JOINT_NAMES),
        "objects": [{"name": "a", "mesh": "a.stl", "scale": 1.0}],
        "info": {},
    }
    save_file(
        {"poses": torch.zeros(3, 30), "object_index": torch.zeros(3, dtype=torch.long)},
        tmp_path / "bad.safetensors",
        metadata={"evograsp": json.dumps(meta)},
    )
    with pytest.raises(InputError) as e:
        GraspSet.load(tmp_path / "bad.safetensors")
    assert "(N, 33)" in one_line(e) and "bad.safetensors" in str(e.value)
    save_file({"poses": torch.zeros(3, 33)}, tmp_path / "plain.safetensors")
    with pytest.raises(InputError, match="not an evograsp grasp file"):
        GraspSet.load(tmp_path / "plain.safetensors")
    (tmp_path / "pickle.safetensors").write_bytes(pickle.dumps({"poses": np.zeros((3, 33))}))
    with pytest.raises(InputError, match="not a valid evograsp grasp file"):
        GraspSet.load(tmp_path / "pickle.safetensors")
    meta["joint_names"] = list(reversed(JOINT_NAMES))
    save_file(
        {"poses": torch.zeros(3, 33), "object_index": torch.zeros(3, dtype=torch.long)},
        tmp_path / "order.safetensors",
        metadata={"evograsp": json.dumps(meta)},
    )
    with pytest.raises(InputError, match="joint names"):
        GraspSet.load(tmp_path / "order.safetensors")
    with pytest.raises(InputError, match="not found"):
        GraspSet.load(tmp_path / "missing.safetensors")


def test_a_failed_save_leaves_no_half_written_file(tmp_path, monkeypatch):
    path = tmp_path / "grasps.safetensors"
    small_set().save(path)
    before = path.read_bytes()

    def disk_full(_fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", disk_full)
    bigger = small_set(10)
    with pytest.raises(OSError):
        bigger.save(path)
    with pytest.raises(OSError):
        bigger.save(tmp_path / "new.safetensors")
    assert path.read_bytes() == before  # the old file, whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grasps.safetensors"]  # no temp files, no new file


# --- acceptance: converted real data is physically plausible ----------------------------------------


@pytest.fixture(scope="module")
def multidex_test_check(multidex_root):
    grasps = load_dataset("multidex", multidex_root, split="test")
    return grasps, check_grasps(grasps)


@pytest.mark.shared
def test_acceptance_multidex(multidex_test_check):
    grasps, res = multidex_test_check
    assert res["num_grasps"] == 1377 and res["num_objects"] == 10
    assert res["penetration_mm_median"] < 3.0, res["penetration_mm_median"]
    assert res["contact_ratio"] >= 0.9, res["contact_ratio"]
    assert all(o["penetration_mm_median"] < 4.5 for o in res["objects"].values())  # 0.8–4.4 mm is GT's spread
    assert res["limit_violations"] == int((grasps.extras["limit_violation"] > 1e-6).sum())


@pytest.mark.shared
def test_acceptance_fails_for_grasps_moved_away(multidex_test_check):
    """The same statistics on grasps moved 10 cm away from the object (radially) fail: the check can fail."""
    grasps, _ = multidex_test_check
    pick = torch.cat([grasps.indices_of(k)[:20] for k in range(3)])
    g = grasps.subset(pick)
    hand = load_hand()
    palm = hand.link_frames(g.poses)[1][:, hand.body_names.index("robot0:palm")]
    moved = g.poses.clone()
    moved[:, :3] += 0.1 * torch.nn.functional.normalize(palm, dim=-1)
    res = check_grasps(GraspSet(moved, g.object_index, g.objects))
    assert res["contact_ratio"] < 0.2 and res["penetration_mm_median"] == 0.0


@pytest.mark.shared
@pytest.mark.slow
def test_acceptance_dexgraspnet(dexgraspnet_root):
    """Two of the sample's five scales (their SDF grids take most of the time; all five: docs/FORMAT.md)."""
    grasps = load_dataset("dexgraspnet", dexgraspnet_root)
    keep = [k for k, o in enumerate(grasps.objects) if o.scale in (0.06, 0.08)]
    res = check_grasps(grasps.subset(torch.cat([grasps.indices_of(k) for k in keep])))
    assert res["num_objects"] == 2 and res["num_grasps"] == 144
    assert res["penetration_mm_median"] < 3.0 and res["contact_ratio"] >= 0.9, res
