"""``evograsp grasp`` with the shipped models: a canonical grasp file for any mesh, reproducible by seed,
and one clear line (exit 2) for each kind of bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
import trimesh

from evograsp.cli import main
from evograsp.data import GraspSet
from evograsp.hand import load_hand
from evograsp.models import GraspModel
from evograsp.models.shipped import shipped_model_path
from tiny import one_line_error, tiny_config, tiny_model


@pytest.fixture(scope="module")
def mug(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("grasp_cli") / "can.stl"
    trimesh.creation.cylinder(radius=0.033, height=0.11, sections=32).export(path)
    return path


def test_shipped_models_load_and_are_what_their_cards_say():
    for name, kind in (("consistency", "consistency"), ("teacher", "teacher")):
        path = shipped_model_path(name)
        model = GraspModel.from_pretrained(path)
        assert model.config.kind == kind and (path / "MODEL_CARD.md").is_file()
        assert (path / "model.safetensors").stat().st_size < 15e6  # fp16, both together ≤ 30 MB


@pytest.mark.slow
def test_grasp_writes_a_reproducible_canonical_file(mug, tmp_path, capsys):
    a, b, c = (tmp_path / f"{n}.safetensors" for n in "abc")
    assert main(["grasp", "--mesh", str(mug), "--num", "6", "--steps", "4", "--seed", "1", "--out", str(a)]) == 0
    assert "wrote 6 grasps" in capsys.readouterr().out
    assert main(["grasp", "--mesh", str(mug), "--num", "6", "--steps", "4", "--seed", "1", "--out", str(b)]) == 0
    assert main(["grasp", "--mesh", str(mug), "--num", "6", "--steps", "2", "--no-guidance", "--out", str(c)]) == 0
    ga, gb, gc = GraspSet.load(a), GraspSet.load(b), GraspSet.load(c)
    assert ga.poses.shape == (6, 33) and torch.equal(ga.poses, gb.poses) and not torch.equal(ga.poses, gc.poses)
    hand = load_hand()
    q = ga.poses[:, 9:]
    assert (q >= hand.joint_lower - 1e-6).all() and (q <= hand.joint_upper + 1e-6).all()
    meta = ga.info
    assert meta["guided"] and meta["refine_steps"] == 0 and meta["steps"] == 4 and meta["timesteps"] == [99, 74, 49, 24]
    assert meta["project_steps"] == 20  # the output ends with the projection out of the object
    assert meta["oversample"] == 3  # the best-ranked third of three times as many drawn
    assert meta["ranking"] == "critic"  # ranked by the ShadowHand's shipped critic
    d = tmp_path / "d.safetensors"
    assert main(["grasp", "--mesh", str(mug), "--num", "6", "--seed", "1", "--oversample", "1", "--out", str(d)]) == 0
    assert GraspSet.load(d).info["oversample"] == 1 and not torch.equal(GraspSet.load(d).poses, ga.poses)
    meta_c = gc.info
    assert not meta_c["guided"] and meta_c["refine_steps"] == 0


def test_bad_inputs_give_one_line(mug, tmp_path, capsys):
    out = str(tmp_path / "g.safetensors")
    # a mesh in millimetres
    mm = tmp_path / "can_mm.stl"
    trimesh.creation.cylinder(radius=33.0, height=110.0, sections=32).export(mm)
    assert main(["grasp", "--mesh", str(mm), "--out", out]) == 2
    assert "--scale" in one_line_error(capsys)
    # an unreadable mesh
    junk = tmp_path / "junk.obj"
    junk.write_text("this is not a mesh\n")
    assert main(["grasp", "--mesh", str(junk), "--out", out]) == 2
    one_line_error(capsys)
    # a checkpoint whose weights do not match its config
    foreign = tmp_path / "foreign"
    tiny_model("consistency").save_pretrained(foreign)
    cfg = tiny_config("consistency").to_dict()
    cfg["denoiser"]["width"] = 48
    (foreign / "config.json").write_text(json.dumps(cfg))
    assert main(["grasp", "--mesh", str(mug), "--model", str(foreign), "--out", out]) == 2
    assert "config" in one_line_error(capsys)
    # a truncated weights file
    trunc = tmp_path / "trunc"
    tiny_model("consistency").save_pretrained(trunc)
    w = trunc / "model.safetensors"
    w.write_bytes(w.read_bytes()[:1000])
    assert main(["grasp", "--mesh", str(mug), "--model", str(trunc), "--out", out]) == 2
    assert "truncated" in one_line_error(capsys)
    assert main(["grasp", "--mesh", str(mug), "--num", "0", "--out", out]) == 2
    assert main(["grasp", "--mesh", str(mug), "--refine", "-1", "--out", out]) == 2
    assert not Path(out).exists()  # nothing half-written


@pytest.mark.slow
def test_verify_writes_the_drawn_grasps_that_held_first_with_their_verdicts(mug, tmp_path, capsys):
    from evograsp.objects import load_object
    from evograsp.sampling import GraspSampler
    from evograsp.sampling.defaults import SAMPLING
    from evograsp.sim import evaluate_object

    out = tmp_path / "v.safetensors"
    args = ["grasp", "--mesh", str(mug), "--num", "3", "--oversample", "2", "--seed", "2", "--out", str(out)]
    assert main([*args, "--verify", "--workers", "1"]) == 0
    assert "drawn grasps held" in capsys.readouterr().out
    got = GraspSet.load(out)
    info = got.info["verify"]
    assert info["protocol"] == "v3" and info["candidates"] == 6 and len(got) == 3
    # the candidates are the default pipeline's own draws, all of them
    obj = load_object(mug)
    model = GraspModel.from_pretrained(shipped_model_path("consistency"))
    drawn = GraspSampler(model, SAMPLING.replace(oversample=1)).sample(obj, 6, seed=2).poses
    index = [int((drawn - p).abs().amax(1).argmin()) for p in got.poses]
    assert torch.allclose(drawn[index], got.poses, atol=1e-6) and len(set(index)) == 3
    # the verdicts are the judge's, and every grasp that held is written before any that did not
    again = evaluate_object(obj, got.poses, workers=1, progress=False)
    held = got.extras["suc6"]
    assert torch.equal(held, torch.as_tensor(again.suc6)) and info["written_held"] == int(held.sum())
    assert held.tolist() == sorted(held.tolist(), reverse=True)
    assert int(held.sum()) == min(3, info["held"]) and 3 <= info["judged"] <= 6
    assert info["judged"] == 6 or info["written_held"] == 3  # judging stops once as many held as are written


def test_verify_writes_what_judging_every_candidate_would(mug, monkeypatch):
    """The early stop (rank order, a batch at a time) changes which grasps are simulated, not which are
    written: against a judge that passes a fixed set, the written grasps are the held ones by rank."""
    from types import SimpleNamespace

    import numpy as np

    from evograsp import sim
    from evograsp.objects import load_object
    from evograsp.objects.sdf import SDFBank
    from evograsp.sampling import GraspSampler
    from evograsp.sampling.defaults import SAMPLING
    from evograsp.synth.engine import VERDICTS
    from evograsp.synth.verify import verified_sample

    judged = []

    def judge(obj, poses, **kw):  # holds every grasp whose wrist is on the +x side of the object
        judged.append(len(poses))
        ok = (poses[:, 0] > 0).numpy()
        arrays = {v: ok.copy() if v in ("suc6", "suc1", "admissible") else np.zeros(len(poses)) for v in VERDICTS}
        return SimpleNamespace(**arrays, sim_seconds=0.0, protocol=SimpleNamespace(version="fake"))

    monkeypatch.setattr(sim, "evaluate_object", judge)
    model, obj = tiny_model("consistency", seed=3), load_object(mug)
    config = SAMPLING.replace(project_steps=2)
    for num, k in ((4, 3), (2, 5)):
        judged.clear()
        got = verified_sample(model, obj, num, config.replace(oversample=k), seed=5)
        drawn = GraspSampler(model, config.replace(oversample=1)).sample(obj, num * k, seed=5).poses
        bank = SDFBank([obj.collision_sdf]).bind(torch.zeros(len(drawn), dtype=torch.long))
        centres = obj.points.mean(0).expand(len(drawn), 3)
        key = GraspSampler(model, config).ranking(drawn, bank, None, centres).numpy()  # the default's ranking
        held = (drawn[:, 0] > 0).numpy()
        expect = np.lexsort((key, ~held))[:num]
        assert torch.allclose(got.poses, drawn[expect], atol=1e-6)
        assert got.verdicts["suc6"].tolist() == held[expect].tolist()
        assert sum(judged) == got.info["judged"] <= num * k and all(n <= num for n in judged)


def test_verify_options_are_refused_alone_or_wrong_in_one_line(mug, tmp_path, capsys):
    out = tmp_path / "v.safetensors"
    base = ["grasp", "--mesh", str(mug), "--num", "2", "--out", str(out)]
    assert main([*base, "--verify-protocol", "v2"]) == 2
    assert "go with --verify" in one_line_error(capsys)
    assert main([*base, "--verify", "--verify-protocol", "v9"]) == 2
    one_line_error(capsys)
    assert main([*base, "--verify", "--workers", "0"]) == 2
    one_line_error(capsys)
    assert not out.exists()
