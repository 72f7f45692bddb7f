"""The judge can touch the object with the collision shapes DexGraspBench simulates: Menagerie's ShadowHand on our
kinematics (``hand_geometry="benchmark"``), and an object's own convex pieces where it comes with them."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch
import trimesh

from evograsp.errors import InputError
from evograsp.hand.assets import canonical_hand_xml
from evograsp.hand.shadow.benchmark import HAND_BODIES, MENAGERIE_SHADOW, _menagerie_model, benchmark_xml
from evograsp.hand.shadow.constants import MJCF_JOINT_NAMES
from evograsp.objects import load_object
from evograsp.pose import JOINT_NAMES
from evograsp.sim import evaluate_object, get_protocol
from evograsp.sim.protocol import PROTOCOL_V3, Protocol

#: canonical joints whose sign Menagerie's file flips (docs/HANDS.md)
FLIPPED = ("FFJ4", "MFJ4", "THJ2", "THJ1")


def test_the_benchmark_shadowhand_keeps_our_bodies_joints_and_inertias():
    ours = mujoco.MjModel.from_xml_string(canonical_hand_xml(visual_meshes=False))
    bench = mujoco.MjModel.from_xml_string(benchmark_xml())
    assert [ours.body(i).name for i in range(ours.nbody)] == [bench.body(i).name for i in range(bench.nbody)]
    assert [ours.joint(i).name for i in range(ours.njnt)] == [bench.joint(i).name for i in range(bench.njnt)]
    np.testing.assert_array_equal(ours.jnt_range, bench.jnt_range)
    np.testing.assert_array_equal(ours.body_mass, bench.body_mass)
    np.testing.assert_array_equal(ours.body_inertia, bench.body_inertia)
    names = [bench.geom(i).name for i in range(bench.ngeom)]
    assert not any(n.startswith("robot0:C_") and "forearm" not in n and "wrist" not in n for n in names)
    assert (MENAGERIE_SHADOW / "LICENSE").read_text().lstrip().startswith("Apache License")


def test_menagerie_s_shapes_sit_where_menagerie_puts_them_over_random_configurations():
    ours, theirs = mujoco.MjModel.from_xml_string(benchmark_xml()), _menagerie_model()
    do, dt = mujoco.MjData(ours), mujoco.MjData(theirs)
    rng = np.random.default_rng(0)
    worst: dict[str, float] = {}
    for _ in range(50):
        for cname, mname in zip(JOINT_NAMES, MJCF_JOINT_NAMES):
            if cname.startswith("WR"):
                continue
            j = ours.joint(mname)
            v = rng.uniform(*j.range)
            do.qpos[j.qposadr[0]] = v
            dt.qpos[theirs.joint("rh_" + cname).qposadr[0]] = -v if cname in FLIPPED else v
        mujoco.mj_kinematics(ours, do)
        mujoco.mj_kinematics(theirs, dt)
        po, pt = ours.body("robot0:palm").id, theirs.body("rh_palm").id
        for b in HAND_BODIES:
            mine = [g for g in range(ours.ngeom) if ours.geom_bodyid[g] == ours.body("robot0:" + b).id]
            mine = [g for g in mine if ours.geom(g).name.startswith("bench:")]
            src = [g for g in range(theirs.ngeom) if theirs.geom_bodyid[g] == theirs.body("rh_" + b).id]
            src = [g for g in src if theirs.geom_contype[g] or theirs.geom_conaffinity[g]]
            assert len(mine) == len(src) > 0, b
            for a, c in zip(mine, src):
                assert ours.geom_type[a] == theirs.geom_type[c]
                np.testing.assert_allclose(ours.geom_size[a], theirs.geom_size[c])
                xo = do.xmat[po].reshape(3, 3).T @ (do.geom_xpos[a] - do.xpos[po])
                xt = dt.xmat[pt].reshape(3, 3).T @ (dt.geom_xpos[c] - dt.xpos[pt])
                worst[b] = max(worst.get(b, 0.0), float(np.linalg.norm(xo - xt)))
    # the palm and the first three fingers are the same kinematics: the shapes coincide; the thumb and the
    # little finger's joints sit slightly differently in the two models (fingertips 0.4 / 1.8 mm apart)
    exact = [b for b in HAND_BODIES if not b.startswith(("th", "lf"))]
    assert max(worst[b] for b in exact) < 1e-6
    assert max(worst[b] for b in HAND_BODIES if b.startswith("th")) < 1e-3
    assert max(worst[b] for b in HAND_BODIES if b.startswith("lf")) < 4e-3


def test_the_benchmark_hand_touches_itself_but_not_across_menagerie_s_excluded_pairs():
    m = mujoco.MjModel.from_xml_string(benchmark_xml())
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert d.ncon == 0  # the open hand: no part inside another
    assert m.nexclude >= 7
    # the thumb swung over the palm and curled into the index finger: the two collide
    d.qpos[:] = 0
    for n, v in (("robot0:THJ4", 1.0), ("robot0:THJ3", 1.2), ("robot0:THJ1", 0.2), ("robot0:THJ0", 1.5)):
        d.qpos[m.joint(n).qposadr[0]] = v
    for n in ("robot0:FFJ2", "robot0:FFJ1"):
        d.qpos[m.joint(n).qposadr[0]] = 1.2
    mujoco.mj_forward(m, d)
    assert d.ncon > 0
    # the canonical hand's geoms never touch each other
    own = mujoco.MjModel.from_xml_string(canonical_hand_xml(visual_meshes=False))
    od = mujoco.MjData(own)
    od.qpos[:] = d.qpos
    mujoco.mj_forward(own, od)
    assert od.ncon == 0


def test_hand_geometry_is_a_validated_protocol_field_and_v3_keeps_its_own():
    assert PROTOCOL_V3.hand_geometry == "own"
    assert get_protocol("dexgraspbench").hand_geometry == "benchmark"
    with pytest.raises(InputError, match="hand_geometry"):
        Protocol(version="x", hand_geometry="menagerie")


def test_a_grasp_judged_with_the_benchmark_geometry_touches_with_menagerie_s_shapes():
    from evograsp.sim import worker

    box = load_object_box()
    pose = torch.zeros(1, 33)
    pose[0, 3], pose[0, 7] = 1.0, 1.0  # identity rotation (rot6d), the hand 30 cm away
    pose[0, 0] = 0.3
    seen = []
    real = worker.scene_for

    def spy(spec):
        seen.append((spec.protocol.version, spec.hand_xml))
        return real(spec)

    worker.scene_for = spy
    try:
        evaluate_object(box, pose, "dexgraspbench", workers=1, progress=False)
        evaluate_object(box, pose, "v3", workers=1, progress=False)
    finally:
        worker.scene_for = real
    by = {}
    for version, xml in seen:
        by.setdefault(version, set()).add("bench:ffdistal0" in xml)
    assert by == {"dexgraspbench": {True}, "v3": {False}}


def load_object_box():
    from evograsp.objects import object_from_mesh

    return object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.04)), "box")


def _dgb_object(root, pieces):
    (root / "mesh").mkdir(parents=True)
    (root / "urdf" / "meshes").mkdir(parents=True)
    trimesh.creation.box((0.6, 0.5, 0.4)).export(root / "mesh" / "simplified.obj")
    for i, p in enumerate(pieces):
        (root / "urdf" / "meshes" / f"convex_piece_{i:03d}.obj").write_text(p)
    return root / "mesh" / "simplified.obj"


def _obj_text(mesh: trimesh.Trimesh) -> str:
    return trimesh.exchange.obj.export_obj(mesh)


def test_a_mesh_that_comes_with_its_convex_pieces_is_simulated_with_them(tmp_path):
    halves = [trimesh.creation.box((0.3, 0.5, 0.4)), trimesh.creation.box((0.3, 0.5, 0.4))]
    halves[0].apply_translation((-0.15, 0, 0))
    halves[1].apply_translation((0.15, 0, 0))
    path = _dgb_object(tmp_path / "obj", [_obj_text(h) for h in halves])
    g = load_object(path, 0.1)
    parts = g.convex_parts
    assert len(parts) == 2
    np.testing.assert_allclose(np.concatenate([v for v, _ in parts]).min(0), [-0.03, -0.025, -0.02], atol=1e-9)
    # the pieces are part of the object's identity: other pieces, another cache entry
    plain = tmp_path / "plain.obj"
    plain.write_bytes(path.read_bytes())
    assert load_object(plain, 0.1).key != g.key


def test_a_broken_convex_piece_is_refused_in_one_line(tmp_path):
    path = _dgb_object(tmp_path / "obj", ["v 0 0 0\nv 1 0 0\nf 1 2 1\n"])
    with pytest.raises(InputError, match="convex piece") as e:
        _ = load_object(path, 0.1).convex_parts
    assert "\n" not in str(e.value)


def test_an_object_folder_evograsp_exports_is_read_back_with_the_pieces_it_wrote(tmp_path):
    from evograsp.data.dexgraspbench import write_object_folder

    a, b = trimesh.creation.box((0.03, 0.05, 0.04)), trimesh.creation.icosphere(radius=0.02)
    a.apply_translation((-0.015, 0, 0))
    b.apply_translation((0.02, 0, 0))
    parts = [(np.asarray(m.vertices), np.asarray(m.faces)) for m in (a, b)]
    write_object_folder(tmp_path / "obj", parts, 1e-4)
    back = load_object(tmp_path / "obj" / "mesh" / "coacd.obj").convex_parts
    assert len(back) == 2
    for (v, f), (v2, f2) in zip(parts, back):
        np.testing.assert_allclose(v2, v, atol=1e-9)
        np.testing.assert_array_equal(f2, f)
