"""The grasp critic: its features, its checkpoint, its training on judged grasps, and the over-sampling it ranks."""

from __future__ import annotations

import pytest
import torch
import trimesh

from evograsp.cli import main
from evograsp.data import GraspSet
from evograsp.errors import InputError
from evograsp.hand import load_hand
from evograsp.models.critic import CriticConfig, GraspCritic, critic_features, feature_count
from evograsp.objects import load_object, object_from_mesh
from evograsp.objects.sdf import SDFBank
from evograsp.pose import make_pose, random_rotations, split_pose
from tiny import one_line_error, synthetic_grasps, tiny_model


def _box():
    return object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.08)), "box")


def _poses(n: int, seed: int = 0) -> torch.Tensor:
    hand, gen = load_hand(), torch.Generator().manual_seed(seed)
    rot = random_rotations(n, gen)
    trans = torch.randn(n, 3, generator=gen) * 0.01 - (rot @ torch.tensor([0.01, -0.03, 0.1])[:, None])[..., 0]
    q = hand.joint_lower + (hand.joint_upper - hand.joint_lower) * torch.rand(n, 24, generator=gen)
    return make_pose(trans, rot, q)


def _features(obj, poses):
    bound = SDFBank([obj.sdf]).bind(torch.zeros(len(poses), dtype=torch.long))
    return critic_features(load_hand(), poses, bound, obj.points.mean(0).expand(len(poses), 3))


def test_critic_features_are_the_hands_view_so_moving_hand_and_object_together_changes_none():
    obj, poses = _box(), _poses(6)
    x = _features(obj, poses)
    assert x.shape == (6, feature_count(load_hand())) and torch.isfinite(x).all()
    # the same scene in another object frame: the object rotated and moved, every hand with it
    rot = random_rotations(1, torch.Generator().manual_seed(3))[0].double()
    move = torch.tensor([0.02, -0.01, 0.03], dtype=torch.float64)
    mesh = obj.mesh.copy()
    mesh.apply_transform(_homogeneous(rot, move))
    moved = object_from_mesh(mesh, "box-moved")
    t, r, q = split_pose(poses)
    R = r.double()
    new = make_pose((t.double() @ rot.T + move).float(), (rot @ R).float(), q)
    y = _features(moved, new)
    # the distances come from two SDF grids sampled in two frames: equal to the grid's resolution
    assert torch.allclose(x, y, atol=0.15), (x - y).abs().max()
    assert (x - y).abs().mean() < 0.02


def _homogeneous(rot, move):
    import numpy as np

    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot.numpy(), move.numpy()
    return m


def test_a_saved_critic_reads_back_bit_for_bit_and_a_broken_folder_is_one_clear_error(tmp_path):
    critic = GraspCritic(CriticConfig(features=feature_count(load_hand()), width=16))
    critic.mean.normal_()
    critic.save_pretrained(tmp_path / "c")
    back = GraspCritic.from_pretrained(tmp_path / "c")
    x = torch.randn(5, critic.config.features)
    assert torch.equal(critic.eval()(x), back(x)) and back.config == critic.config
    with pytest.raises(InputError, match="not a critic folder"):
        GraspCritic.from_pretrained(tmp_path)
    (tmp_path / "c" / "model.safetensors").write_bytes(b"not safetensors")
    with pytest.raises(InputError, match="unreadable"):
        GraspCritic.from_pretrained(tmp_path / "c")


def _judged_file(tmp_path, per_object: int = 48):
    """Random grasps of two primitives, "held" where fewer of the hand's contacts are inside the object than
    in half of them (a rule the features carry, as a judge's verdicts depend on where the hand touches)."""
    path = synthetic_grasps(tmp_path, per_object=per_object, seed=1)
    gs = GraspSet.load(path)
    hand = load_hand()
    held = torch.zeros(len(gs), dtype=torch.bool)
    for k, ref in enumerate(gs.objects):
        idx = gs.indices_of(k)
        obj = load_object(ref.mesh, ref.scale)
        bound = SDFBank([obj.sdf]).bind(torch.zeros(len(idx), dtype=torch.long))
        inside = (bound(hand.contact_points(gs.poses[idx])) < 0).float().mean(-1)
        held[idx] = inside < inside.median()
    gs.extras["suc6"] = held
    gs.info["protocol"] = "fake"
    return gs.save(tmp_path / "judged.safetensors")


def test_the_critic_learns_a_verdict_its_features_carry_on_objects_it_did_not_see(tmp_path):
    from evograsp.training.critic import train_critic

    path = _judged_file(tmp_path, per_object=160)
    s = train_critic([path], tmp_path / "critic", epochs=40, folds=2, show_progress=False)
    cv = s["cross_validation"]
    assert s["grasps"] == 320 and s["protocol"] == "fake"
    assert cv["within_object_auc"] > 0.75, cv
    assert cv["top32_critic"] > cv["top32_drawn_order"]
    critic = GraspCritic.from_pretrained(tmp_path / "critic")
    assert critic.config.protocol == "fake" and (tmp_path / "critic" / "MODEL_CARD.md").is_file()
    assert "/tmp" not in (tmp_path / "critic" / "train_summary.json").read_text()  # no machine paths


def test_training_a_critic_refuses_grasps_without_verdicts_or_all_alike_before_writing(tmp_path):
    from evograsp.training.critic import train_critic

    path = synthetic_grasps(tmp_path, per_object=4)
    with pytest.raises(InputError, match="no per-grasp verdicts"):
        train_critic([path], tmp_path / "c1", show_progress=False)
    gs = GraspSet.load(path)
    gs.extras["suc6"] = torch.ones(len(gs), dtype=torch.bool)
    gs.info["protocol"] = "fake"
    with pytest.raises(InputError, match="same verdict"):
        train_critic([gs.save(tmp_path / "all.safetensors")], tmp_path / "c2", show_progress=False)
    with pytest.raises(InputError, match="no such grasp file"):
        train_critic([tmp_path / "missing.safetensors"], tmp_path / "c3", show_progress=False)
    assert not (tmp_path / "c1").exists() and not (tmp_path / "c2").exists()


def test_with_a_critic_the_oversampling_keeps_the_grasps_it_ranks_first(tmp_path):
    from evograsp.sampling import GraspSampler
    from evograsp.sampling.sampler import critic_key

    obj, model = _box(), tiny_model("consistency")
    torch.manual_seed(0)
    critic = GraspCritic(CriticConfig(features=feature_count(load_hand()), width=16)).eval()
    every = GraspSampler.raw(model, project_steps=2).sample(obj, 8, steps=2, seed=5)
    best = GraspSampler.raw(model, project_steps=2, oversample=4, ranking="critic", critic=critic).sample(
        obj, 2, steps=2, seed=5
    )
    hand = GraspSampler(model).metric_hand
    bound = SDFBank([obj.collision_sdf]).bind(every.obj_index)
    key = critic_key(critic, hand, every.poses, bound, obj.points.mean(0).expand(8, 3))
    assert torch.equal(best.poses, every.poses[torch.argsort(key, stable=True)[:2]])
    gap = GraspSampler.raw(model, project_steps=2, oversample=4, ranking="contact").sample(obj, 2, steps=2, seed=5)
    assert gap.poses.shape == best.poses.shape
    with pytest.raises(InputError, match="ranking 'contact'"):
        GraspSampler.raw(model, oversample=2, ranking="contact", critic=critic)
    with pytest.raises(InputError, match="unknown ranking"):
        GraspSampler.raw(model, ranking="best")
    leap_critic = GraspCritic(CriticConfig(hand="leap", features=10, width=4))
    with pytest.raises(InputError, match="leap critic cannot rank shadow"):
        GraspSampler.raw(model, oversample=2, critic=leap_critic)


def test_train_critic_and_grasp_with_it_from_the_command_line(tmp_path, capsys, monkeypatch):
    path = _judged_file(tmp_path, per_object=24)
    argv = ["train", "critic", str(path), "--out", str(tmp_path / "cr"), "--epochs", "5", "--folds", "2"]
    monkeypatch.setattr("sys.argv", ["evograsp", *argv, "--notes", "Made by hand."])
    assert main([*argv, "--notes", "Made by hand."]) == 0
    assert "on unseen objects (2 folds)" in capsys.readouterr().out
    card = (tmp_path / "cr" / "MODEL_CARD.md").read_text()
    assert card.count("Made by hand.") == 1 and "--folds 2 --notes …`" in card  # the notes once, the command whole
    mesh = tmp_path / "meshes" / "box.stl"
    model = tmp_path / "cm"
    tiny_model("consistency").save_pretrained(model)
    out = tmp_path / "g.safetensors"
    base = ["grasp", "--mesh", str(mesh), "--model", str(model), "--num", "2", "--steps", "2", "--out", str(out)]
    assert main([*base, "--critic", str(tmp_path / "cr")]) == 0
    assert GraspSet.load(out).info["ranking"] == "critic"
    assert main([*base, "--ranking", "contact"]) == 0
    assert GraspSet.load(out).info["ranking"] == "contact gap"
    out.unlink()
    assert main([*base, "--critic", str(tmp_path / "cr"), "--ranking", "contact"]) == 2
    assert "--critic" in one_line_error(capsys)
    assert main([*base, "--ranking", "best"]) == 2
    one_line_error(capsys)
    assert not out.exists()


def test_a_run_folder_gives_its_shards_and_a_folder_without_any_is_refused(tmp_path):
    from evograsp.training.critic import labelled_files

    (tmp_path / "run" / "objects").mkdir(parents=True)
    for name in ("b", "a"):
        (tmp_path / "run" / "objects" / f"{name}.safetensors").write_bytes(b"")
    got = labelled_files([tmp_path / "run"])
    assert [p.name for p in got] == ["a.safetensors", "b.safetensors"]
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="without objects"):
        labelled_files([tmp_path / "empty"])


def test_every_hand_ships_a_critic_of_its_own_features_and_its_default_judge_and_auto_ranks_by_it():
    from evograsp.models.shipped import load_critic, shipped_critic_path
    from evograsp.sampling import GraspSampler

    # the ShadowHand's learnt DexGraspBench's verdicts; LEAP's and Allegro's their default judge's (v3)
    for hand, protocol in (("shadow", "dexgraspbench"), ("leap", "v3"), ("allegro", "v3")):
        path = shipped_critic_path(hand)
        critic = load_critic(hand=hand)
        assert critic.config.hand == hand and critic.config.protocol == protocol
        assert critic.config.features == feature_count(load_hand(hand=hand))
        assert f"**Hand**: {hand}" in (path / "MODEL_CARD.md").read_text()
        model = tiny_model("consistency", hand=hand)
        assert GraspSampler(model).ranking_name == "critic"  # "auto": the hand's critic
        assert GraspSampler(model, ranking="contact").ranking_name == "contact gap"


def test_ranking_critic_is_refused_in_one_line_for_a_hand_that_ships_none(monkeypatch):
    from evograsp.models import shipped
    from evograsp.sampling import GraspSampler

    monkeypatch.setattr(shipped, "shipped_critic_path", lambda hand="shadow": None)
    model = tiny_model("consistency", hand="leap")
    assert GraspSampler(model).ranking_name == "contact gap"  # "auto": the critic only where one ships
    with pytest.raises(InputError, match="no critic is shipped for the leap hand"):
        GraspSampler(model, ranking="critic")
