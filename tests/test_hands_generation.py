"""Generation for every hand: the sampler, ``evograsp grasp --hand`` and the data engine's model proposer
make the grasps of the model's own hand (tiny LEAP models, so no trained checkpoint is needed)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import trimesh

from evograsp.cli import main
from evograsp.data import GraspSet
from evograsp.errors import InputError
from evograsp.hand import get_hand, load_hand
from evograsp.models import GraspModel
from evograsp.objects import object_from_mesh
from evograsp.sampling import GraspSampler
from evograsp.synth.engine import SynthConfig, synthesize
from evograsp.synth.sources import procedural_objects
from tiny import one_line_error, tiny_model

LEAP = get_hand("leap")


def tiny_hand_model(hand: str, kind: str = "consistency", seed: int = 0) -> GraspModel:
    """A tiny untrained model of ``hand`` (tests/tiny.py's architecture, sized for that hand's poses)."""
    return tiny_model(kind, seed, hand=hand)


@pytest.fixture(scope="module")
def leap_model(tmp_path_factory) -> Path:
    return tiny_hand_model("leap").save_pretrained(tmp_path_factory.mktemp("leap_model") / "cm")


@pytest.fixture(scope="module")
def can(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("hands_generation") / "can.stl"
    trimesh.creation.cylinder(radius=0.03, height=0.1, sections=24).export(path)
    return path


def test_a_leap_model_samples_leap_poses_projected_and_ranked_with_the_leap_hand(leap_model):
    model = GraspModel.from_pretrained(leap_model)
    assert model.config.hand == "leap" and model.config.denoiser.pose_dim == LEAP.pose_dim == 25
    obj = object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.08)), "box")
    sampler = GraspSampler(model, steps=2, project_steps=2, oversample=2)  # guidance, projection, ranking
    res = sampler.sample(obj, 3, seed=0, table=[-0.04])
    assert res.poses.shape == (3, 25) and res.trajectory.shape == (3, 3, 25) and res.hand == "leap"
    assert torch.isfinite(res.poses).all()
    assert sampler.hand.name == sampler.metric_hand.name == "leap" and len(sampler.hand.surface) == 512
    hand = load_hand(hand="leap")
    q = res.poses[:, 9:]
    assert (q >= hand.joint_lower - 1e-6).all() and (q <= hand.joint_upper + 1e-6).all()
    # a hand model of another hand than the model's is refused, not silently used for its guidance
    with pytest.raises(InputError, match="of the leap hand, not the shadow hand"):
        GraspSampler(model, hand=load_hand(n_surface=512))


def test_grasp_with_hand_leap_writes_a_leap_grasp_file(leap_model, can, tmp_path, capsys):
    out = tmp_path / "leap.safetensors"
    args = ["grasp", "--hand", "leap", "--model", str(leap_model), "--mesh", str(can), "--num", "2"]
    assert main([*args, "--steps", "2", "--project", "2", "--oversample", "1", "--out", str(out)]) == 0
    assert "wrote 2 grasps" in (said := capsys.readouterr().out) and "leap hand" in said
    gs = GraspSet.load(out)
    assert gs.hand == "leap" and gs.poses.shape == (2, 25) and gs.info["model"] == str(leap_model)
    # the table check judges the LEAP hand's waypoints (the ShadowHand's would not fit 25-number poses)
    tab = tmp_path / "table.safetensors"
    assert main([*args, "--steps", "1", "--project", "0", "--oversample", "1", "--table", "--out", str(tab)]) == 0
    on_table = GraspSet.load(tab)
    assert on_table.hand == "leap" and on_table.info["table"]["height"] == pytest.approx(-0.05)
    assert len(on_table) + on_table.info["table_dropped"] == 2


def test_a_hands_own_sampling_defaults_change_its_post_processing_only_and_reach_library_command_and_demo(
    leap_model, can, tmp_path, capsys
):
    """LEAP's and Allegro's networks sink deeper than the ShadowHand's, so their descriptions set a longer
    projection; ``sampling_defaults(hand)`` is the one place that applies it, and a description that tries to
    change the network's own sampling is refused in one line."""
    import dataclasses

    from evograsp.demo.run import DemoConfig
    from evograsp.hand import HAND_NAMES
    from evograsp.sampling import SAMPLING, sampling_defaults
    from evograsp.sampling.defaults import HAND_SETTINGS

    for name in HAND_NAMES:
        own = sampling_defaults(name)
        assert own == SAMPLING.replace(**dict(get_hand(name).sampling)), name
        assert {k for k, v in own.to_dict().items() if v != SAMPLING.to_dict()[k]} <= set(HAND_SETTINGS), name
    assert sampling_defaults("leap").project_steps > SAMPLING.project_steps
    assert sampling_defaults("allegro").project_steps > SAMPLING.project_steps
    # the library, the demo and the command line take the model's hand's own
    model = GraspModel.from_pretrained(leap_model)
    assert GraspSampler(model).config == sampling_defaults("leap")
    assert GraspSampler(model, oversample=1).config == sampling_defaults("leap").replace(oversample=1)
    assert DemoConfig(hand="leap").sampling() == sampling_defaults("leap")
    out = tmp_path / "leap.safetensors"
    args = ["grasp", "--hand", "leap", "--model", str(leap_model), "--mesh", str(can), "--num", "1", "--steps", "1"]
    assert main([*args, "--oversample", "1", "--out", str(out)]) == 0
    assert f"project {sampling_defaults('leap').project_steps})" in capsys.readouterr().out
    assert GraspSet.load(out).info["project_steps"] == sampling_defaults("leap").project_steps
    assert main([*args, "--project", "3", "--oversample", "1", "--out", str(out)]) == 0  # an option still wins
    assert GraspSet.load(out).info["project_steps"] == 3
    capsys.readouterr()
    bad = dataclasses.replace(LEAP, sampling=(("steps", 2),))
    with pytest.raises(InputError, match="change only project_steps, oversample, not steps"):
        sampling_defaults(bad)
    with pytest.raises(InputError, match="distinct"):
        dataclasses.replace(LEAP, sampling=(("oversample", 2), ("oversample", 3)))


def test_grasp_refuses_a_model_of_another_hand_in_one_line_and_writes_nothing(leap_model, can, tmp_path, capsys):
    out = tmp_path / "g.safetensors"
    assert main(["grasp", "--hand", "shadow", "--model", str(leap_model), "--mesh", str(can), "--out", str(out)]) == 2
    assert "of the leap hand, not the shadow hand" in one_line_error(capsys)
    assert main(["grasp", "--model", str(leap_model), "--mesh", str(can), "--out", str(out)]) == 2  # default: shadow
    one_line_error(capsys)
    assert main(["grasp", "--hand", "robotiq", "--mesh", str(can), "--out", str(out)]) == 2
    assert "unknown hand" in one_line_error(capsys)
    assert not out.exists()


def test_synth_proposes_leap_grasps_with_a_leap_model(leap_model, tmp_path):
    objs = procedural_objects("train", 1, tmp_path / "meshes")
    cfg = SynthConfig(num=2, model=str(leap_model), steps=1, project_steps=2, hand="leap", seed=0)
    res = synthesize(objs, tmp_path / "run", cfg, workers=1, show_progress=False)
    shard = GraspSet.load(next((tmp_path / "run" / "objects").glob("*.safetensors")))
    assert shard.hand == "leap" and shard.poses.shape == (2, 25)
    assert res.summary["proposers"]["model"]["proposed"] == 2 and not res.skipped


def test_synth_refuses_a_model_of_another_hand_before_writing_anything(leap_model, tmp_path, capsys):
    objs = procedural_objects("train", 1, tmp_path / "meshes")
    with pytest.raises(InputError, match="of the leap hand, not the shadow hand"):
        synthesize(objs, tmp_path / "run", SynthConfig(num=2, model=str(leap_model)), workers=1, show_progress=False)
    assert not (tmp_path / "run").exists()
    out = tmp_path / "cli"
    args = ["data", "synth", "--out", str(out), "--procedural", "1", "--model", str(leap_model)]
    assert main([*args, "--hand", "allegro"]) == 2
    assert "of the leap hand, not the allegro hand" in one_line_error(capsys)
    assert not out.exists()  # not even the procedural meshes


def test_self_improvement_refuses_starting_models_of_another_hand(leap_model, tmp_path):
    from evograsp.synth.improve import ImproveConfig, self_improve

    cfg = ImproveConfig(rounds=1, num=2, procedural_first=1, data_format="grasps", data_root="x", split="all")
    with pytest.raises(InputError, match="of the leap hand, not the shadow hand"):
        self_improve(tmp_path / "run", cfg, teacher=str(leap_model), cm=str(leap_model), workers=1)
    assert not (tmp_path / "run").exists()
    with pytest.raises(InputError, match="unknown hand"):
        ImproveConfig(hand="robotiq")
