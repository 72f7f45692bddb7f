"""The data engine: procedural objects, ``data synth`` (propose → judge → keep), resume, refusals."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from evograsp.cli import main
from evograsp.data import load_dataset
from evograsp.data.format import GraspSet
from evograsp.errors import InputError
from evograsp.objects.procedural import FAMILIES, SIZE_RANGE, procedural_mesh, procedural_spec
from evograsp.synth.engine import SynthConfig, synthesize
from evograsp.synth.sources import evaluation_object, mesh_objects, procedural_objects


def test_procedural_objects_are_seeded_closed_and_sized():
    for i in range(len(FAMILIES)):
        spec, mesh = procedural_mesh("train", i)
        again = procedural_mesh("train", i)[1]
        assert np.array_equal(mesh.vertices, again.vertices)
        assert mesh.is_watertight, spec.name
        assert SIZE_RANGE[0] - 1e-9 <= mesh.extents.max() <= SIZE_RANGE[1] + 1e-9
        assert spec.family == list(FAMILIES)[i]
    # the held-out stream is another draw of the same families
    assert procedural_spec("heldout", 0).family == procedural_spec("train", 0).family
    assert procedural_spec("heldout", 0).size != procedural_spec("train", 0).size
    with pytest.raises(InputError, match="split"):
        procedural_spec("test", 0)


def test_evaluation_objects_are_refused(tmp_path):
    assert evaluation_object("contactdb+apple") and evaluation_object("baseball")
    assert evaluation_object("proc-heldout-0003-ellipsoid")
    assert not evaluation_object("proc-train-0003-ellipsoid") and not evaluation_object("contactdb+mug")
    (tmp_path / "m").mkdir()
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    for name in ("baseball", "mybox"):
        box.export(tmp_path / "m" / f"{name}.stl")
    found, excluded = mesh_objects(tmp_path / "m")
    assert [o.name for o in found] == ["mybox"] and excluded == ["baseball"]
    held = procedural_objects("heldout", 1, tmp_path / "meshes")
    with pytest.raises(InputError, match="evaluation objects"):
        synthesize(held, tmp_path / "run", SynthConfig(num=2))


@pytest.fixture(scope="module")
def synth_run(tmp_path_factory):
    """Two procedural objects and a bad mesh (millimetres), 6 proposals each."""
    root = tmp_path_factory.mktemp("synth")
    (root / "meshes").mkdir()
    trimesh.creation.box((60.0, 50.0, 80.0)).export(root / "meshes" / "mm_box.stl")
    objs = mesh_objects(root / "meshes")[0] + procedural_objects("train", 2, root / "run" / "meshes")
    cfg = SynthConfig(num=6, seed=1)
    res = synthesize(objs, root / "run", cfg, workers=1, show_progress=False)
    return root, objs, cfg, res


@pytest.mark.slow
def test_synth_keeps_the_judged_successes_with_their_provenance(synth_run):
    root, _, cfg, res = synth_run
    assert list(res.skipped) == ["mm_box"] and "millimetres" in res.skipped["mm_box"]
    shards = sorted((root / "run" / "objects").glob("*.safetensors"))
    assert len(shards) == 2
    total = 0
    for path in shards:
        shard = GraspSet.load(path)
        assert len(shard) == cfg.num
        for key in ("proposer", "suc6", "suc1", "admissible", "pen_mm", "displacement_mm"):
            assert key in shard.extras
        # what is kept is exactly what the judge passed (Suc.6 implies admissible)
        assert torch.equal(shard.extras["suc6"] & ~shard.extras["admissible"], torch.zeros(cfg.num, dtype=torch.bool))
        total += int(shard.extras["suc6"].sum())
    s = res.summary
    assert s["kept"] == total == s["proposers"]["model"]["kept"]
    assert s["proposers"]["model"]["proposed"] == 2 * cfg.num
    if total:
        kept = load_dataset("grasps", root / "run" / "grasps.safetensors")
        assert len(kept) == total and bool(kept.extras["suc6"].all())
        assert all(not o.name.startswith("proc-heldout") for o in kept.objects)


@pytest.mark.slow
def test_synth_resumes_and_refuses_other_settings(synth_run):
    root, objs, cfg, res = synth_run
    shard = next((root / "run" / "objects").glob("*.safetensors"))
    before = shard.stat().st_mtime_ns
    again = synthesize(objs, root / "run", cfg, workers=1, show_progress=False)
    assert shard.stat().st_mtime_ns == before  # finished objects are not redone
    assert again.summary["kept"] == res.summary["kept"]
    with pytest.raises(InputError, match="other settings"):
        synthesize(objs, root / "run", SynthConfig(num=7, seed=1), workers=1, show_progress=False)


def test_synth_command_errors(tmp_path):
    assert main(["data", "synth", "--out", str(tmp_path / "o")]) == 2  # nothing to synthesise on
    assert main(["data", "synth", "--out", str(tmp_path / "o"), "--procedural", "1", "--proposer", "magic"]) == 2
    assert main(["data", "synth", "--out", str(tmp_path / "o"), "--meshes", str(tmp_path / "none")]) == 2
    assert not (tmp_path / "o" / "grasps.safetensors").exists()


@pytest.mark.slow
def test_synth_on_ray_matches_local_workers(tmp_path):
    pytest.importorskip("ray")
    objs = procedural_objects("train", 1, tmp_path / "meshes")
    cfg = SynthConfig(num=3, seed=2, project_steps=5)
    local = synthesize(objs, tmp_path / "a", cfg, workers=1, show_progress=False)
    remote = synthesize(objs, tmp_path / "b", cfg, workers=1, backend="ray", show_progress=False)
    a = GraspSet.load(next((tmp_path / "a" / "objects").glob("*.safetensors")))
    b = GraspSet.load(next((tmp_path / "b" / "objects").glob("*.safetensors")))
    assert torch.equal(a.poses, b.poses)
    assert torch.equal(a.extras["displacement_mm"].nan_to_num(-1), b.extras["displacement_mm"].nan_to_num(-1))
    assert local.summary["kept"] == remote.summary["kept"]


def test_training_reads_synthesised_files_beside_the_dataset(tmp_path):
    from evograsp.data.format import ObjectRef
    from evograsp.data.merge import concat_sets

    trimesh.creation.box((0.05, 0.05, 0.05)).export(tmp_path / "b.stl")
    one = GraspSet(torch.zeros(2, 33), torch.zeros(2, dtype=torch.long), [ObjectRef("b", str(tmp_path / "b.stl"))])
    two = GraspSet(
        torch.ones(3, 33), torch.tensor([0, 1, 1]), [ObjectRef("b", str(tmp_path / "b.stl")), ObjectRef("c", "x")]
    )
    both = concat_sets([one, two])
    assert len(both) == 5 and [o.name for o in both.objects] == ["b", "b", "c"]
    assert both.object_index.tolist() == [0, 0, 1, 2, 2]
    one.save(tmp_path / "g.safetensors")
    assert len(load_dataset("grasps", tmp_path / "g.safetensors", limit=1)) == 1
    with pytest.raises(InputError, match=r"no '.*' split"):
        load_dataset("grasps", tmp_path / "g.safetensors", split="train")


def test_merged_grasp_sets_keep_their_hand_and_two_hands_are_refused(tmp_path):
    from evograsp.data.format import ObjectRef
    from evograsp.data.merge import concat_sets
    from evograsp.hand import get_hand

    dim = get_hand("allegro").pose_dim
    ref = [ObjectRef("b", str(tmp_path / "b.stl"))]
    one, two = (GraspSet(torch.zeros(n, dim), torch.zeros(n, dtype=torch.long), ref, hand="allegro") for n in (2, 3))
    both = concat_sets([one, two])  # an Allegro training run with --extra-data reads its files through this
    assert both.hand == "allegro" and both.poses.shape == (5, dim)
    shadow = GraspSet(torch.zeros(1, 33), torch.zeros(1, dtype=torch.long), ref)
    with pytest.raises(InputError, match="different hands"):
        concat_sets([one, shadow])


@pytest.mark.slow
def test_self_improvement_rounds_synthesise_train_evaluate_and_resume(tmp_path):
    from evograsp.synth.improve import ImproveConfig, self_improve

    # a tiny dataset of its own (the engine's output), so the test needs nothing from ../shared
    seed_objs = procedural_objects("train", 1, tmp_path / "seed_meshes", start=5)
    seed = synthesize(seed_objs, tmp_path / "seed", SynthConfig(num=8, seed=3), workers=1, show_progress=False)
    assert seed.kept is not None
    calls = []

    def evaluate(cm, teacher, folder):
        calls.append((cm, teacher))
        return {"cm": cm}

    cfg = ImproveConfig(
        rounds=1,
        num=4,
        procedural_first=1,
        teacher_steps=2,
        distill_steps=2,
        data_format="grasps",
        data_root=str(tmp_path / "seed" / "grasps.safetensors"),
        split="all",
    )
    curve = self_improve(tmp_path / "run", cfg, evaluate=evaluate, workers=1)
    assert [p["round"] for p in curve["rounds"]] == [0, 1]
    assert len(calls) == 2 and calls[1][0].endswith("round1/cm/model") and calls[1][1].endswith("round1/teacher/model")
    for stage in ("teacher", "cm"):
        assert (tmp_path / "run" / "round1" / stage / "done.json").exists()
    again = self_improve(tmp_path / "run", cfg, evaluate=evaluate, workers=1)
    assert len(calls) == 2 and again["rounds"][1]["eval"] == {"cm": calls[1][0]}  # nothing redone
    with pytest.raises(InputError, match="other settings"):
        self_improve(tmp_path / "run", ImproveConfig(rounds=2, data_root=cfg.data_root), workers=1)
    # the model card of an exported round names the synthesised data and the model it started from
    from evograsp.training.export import export_model

    card = (export_model(tmp_path / "run" / "round1" / "cm", tmp_path / "shipped", "cmd") / "MODEL_CARD.md").read_text()
    assert (
        "round1/synth/grasps.safetensors" in card
        and "Started from" in card
        and "checkpoints/shadow/consistency" in card
    )


@pytest.mark.slow
def test_synth_makes_and_verifies_leap_grasps_with_the_optimizer(tmp_path):
    objs = procedural_objects("train", 1, tmp_path / "meshes")  # a box
    cfg = SynthConfig(num=8, proposers=("optimizer",), hand="leap", optimizer_steps=150, seed=0)
    res = synthesize(objs, tmp_path / "run", cfg, workers=1, show_progress=False)
    shard = GraspSet.load(next((tmp_path / "run" / "objects").glob("*.safetensors")))
    assert shard.hand == "leap" and shard.poses.shape == (8, 25)
    assert {"energy.total", "energy.force_closure", "energy.penetration"} <= set(shard.extras)
    assert res.summary["proposers"]["optimizer"]["proposed"] == 8
    kept = load_dataset("grasps", tmp_path / "run" / "grasps.safetensors")
    assert kept.hand == "leap" and len(kept) == res.summary["kept"] >= 1
    from evograsp.data.check import check_grasps

    assert check_grasps(kept)["num_grasps"] == len(kept)  # data check reads another hand's file
    assert SynthConfig(hand="leap").proposers == ("model",)  # every hand has the model proposer (its own model)
    with pytest.raises(InputError):
        SynthConfig(hand="robotiq", proposers=("optimizer",))


@pytest.mark.slow
def test_relabel_with_the_judge_that_made_a_file_gives_its_verdicts_and_resumes(synth_run, tmp_path):
    from evograsp.synth.relabel import relabel

    root, _, _, _ = synth_run
    shard = GraspSet.load(next((root / "run" / "objects").glob("*.safetensors")))  # every proposal, failed or not
    shard.save(tmp_path / "given.safetensors")
    res = relabel(tmp_path / "given.safetensors", tmp_path / "rl", workers=1, show_progress=False)
    (again,) = [GraspSet.load(p) for p in (tmp_path / "rl" / "objects").glob("*.safetensors")]
    assert torch.equal(again.extras["suc6"], shard.extras["suc6"].bool())
    assert torch.equal(again.extras["previous_suc6"], shard.extras["suc6"].bool())
    assert torch.equal(again.extras["proposer"], shard.extras["proposer"])  # the provenance travels
    s = res.summary
    assert s["given"] == len(shard) and s["kept"] == s["passed_before"] == int(shard.extras["suc6"].sum())
    if s["kept"]:
        kept = GraspSet.load(tmp_path / "rl" / "grasps.safetensors")
        assert bool(kept.extras["suc6"].all()) and kept.info["protocol"] == "v3"
        assert torch.equal(kept.poses, shard.poses[shard.extras["suc6"].bool()])
    # finished objects are not judged again; other settings are refused before anything is written
    path = next((tmp_path / "rl" / "objects").glob("*.safetensors"))
    before = path.stat().st_mtime_ns
    relabel(tmp_path / "given.safetensors", tmp_path / "rl", workers=1, show_progress=False)
    assert path.stat().st_mtime_ns == before
    with pytest.raises(InputError, match="other settings"):
        relabel(tmp_path / "given.safetensors", tmp_path / "rl", protocol="v2", workers=1, show_progress=False)


def test_relabel_refuses_another_hands_file_and_bad_input_in_one_line(tmp_path):
    from evograsp.data.format import ObjectRef

    box = tmp_path / "box.stl"
    trimesh.creation.box((0.05, 0.05, 0.05)).export(box)
    GraspSet(torch.zeros(2, 33), torch.zeros(2, dtype=torch.long), [ObjectRef("box", str(box))]).save(
        tmp_path / "g.safetensors"
    )
    out = tmp_path / "rl"
    assert main(["data", "relabel", str(tmp_path / "g.safetensors"), "--out", str(out), "--hand", "leap"]) == 2
    assert main(["data", "relabel", str(tmp_path / "none.safetensors"), "--out", str(out)]) == 2
    assert main(["data", "relabel", str(tmp_path / "g.safetensors"), "--out", str(out), "--protocol", "v9"]) == 2
    assert not out.exists()


def test_relabel_runs_with_progress_bars_turned_off(tmp_path, monkeypatch, capsys):
    from evograsp.data.format import ObjectRef

    monkeypatch.setenv("EVOGRASP_NO_PROGRESS", "1")
    box = tmp_path / "box.stl"
    trimesh.creation.box((0.05, 0.05, 0.05)).export(box)
    GraspSet(torch.zeros(1, 33), torch.zeros(1, dtype=torch.long), [ObjectRef("box", str(box))]).save(
        tmp_path / "g.safetensors"
    )
    assert (
        main(["data", "relabel", str(tmp_path / "g.safetensors"), "--out", str(tmp_path / "rl"), "--workers", "1"]) == 0
    )
    assert "0 of 1 shadow grasps pass v3" in capsys.readouterr().out
    assert not (tmp_path / "rl" / "grasps.safetensors").exists()
