"""Polishing: a consistency model learns where the projection puts its own samples; rounds resume exactly."""

from __future__ import annotations

import json

import pytest
import torch
from safetensors.torch import load_file

from evograsp.cli import main
from evograsp.errors import InputError
from evograsp.models import GraspModel, batch_objects
from evograsp.sampling import SAMPLING, GraspSampler
from evograsp.training.config import PolishConfig
from evograsp.training.polish import PAIRS_FILE, Polisher, training_objects
from tiny import one_line_error, synthetic_grasps, tiny_model


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return synthetic_grasps(tmp_path_factory.mktemp("polish-data"), per_object=4)


@pytest.fixture(scope="module")
def cm(tmp_path_factory):
    folder = tmp_path_factory.mktemp("polish-cm") / "cm"
    tiny_model("consistency").save_pretrained(folder)
    return folder


def _cfg(data, cm, out, **kw) -> PolishConfig:
    base = dict(
        model=str(cm),
        out=str(out),
        data_format="grasps",
        data_root=str(data),
        rounds=1,
        draws=8,
        step_counts=(2, 1),
        steps=6,
        warmup=2,
        objects_per_batch=2,
        grasps_per_object=4,
        checkpoint_every=3,
        log_every=2,
    )
    return PolishConfig(**{**base, **kw})


def _all_pairs_loss(polisher: Polisher, model: GraspModel, pairs: dict, objects) -> float:
    cond = batch_objects(objects, model.config)
    ids = torch.arange(len(objects))
    with torch.no_grad():
        return float(polisher.loss(model, cond, pairs, torch.arange(len(pairs["x"])), ids, pairs["obj"])[0])


def test_the_pairs_are_the_last_steps_input_and_its_projected_sample_the_best_share_kept(data, cm, tmp_path):
    cfg = _cfg(data, cm, tmp_path, keep=0.5)
    Polisher(cfg).run()
    pairs = load_file(str(tmp_path / "round1" / PAIRS_FILE))
    objects = training_objects(cfg)
    assert len(pairs["x"]) == len(objects) * len(cfg.step_counts) * cfg.draws // 2
    # the 2-step chains' last step is at the second of their timesteps, the 1-step's at the first
    model = GraspModel.from_pretrained(cm)
    two = GraspSampler(model, SAMPLING.replace(steps=2, oversample=1))
    assert set(pairs["t"].tolist()) == {two.sample(objects[0], 1).timesteps[-1], 99}
    for k in range(len(objects)):
        for t in pairs["t"].unique().tolist():
            mine = (pairs["obj"] == k) & (pairs["t"] == t)
            assert int(mine.sum()) == cfg.draws // 2
    # a target is a projected sample: its hand is out of the object, the network's own output was not
    assert pairs["y"].abs().max() < 1e3 and not torch.equal(pairs["x"], pairs["y"])


def test_polishing_lowers_the_distance_to_the_projected_samples(data, cm, tmp_path):
    cfg = _cfg(data, cm, tmp_path, steps=12, lr=1e-3)
    polisher = Polisher(cfg)
    final = polisher.run()
    pairs = load_file(str(tmp_path / "round1" / PAIRS_FILE))
    objects = training_objects(cfg)
    before = _all_pairs_loss(polisher, GraspModel.from_pretrained(cm), pairs, objects)
    after = _all_pairs_loss(polisher, GraspModel.from_pretrained(final), pairs, objects)
    assert after < before
    assert GraspModel.from_pretrained(final).config.kind == "consistency"


def test_a_killed_polishing_resumes_exactly_and_more_rounds_continue_it(data, cm, tmp_path, monkeypatch):
    ref = Polisher(_cfg(data, cm, tmp_path / "ref")).run()
    calls = {"n": 0}
    real = Polisher.loss

    def dies_at_the_fifth_step(self, *args):
        calls["n"] += 1
        if calls["n"] == 5:
            raise KeyboardInterrupt
        return real(self, *args)

    monkeypatch.setattr(Polisher, "loss", dies_at_the_fifth_step)
    with pytest.raises(KeyboardInterrupt):
        Polisher(_cfg(data, cm, tmp_path / "run")).run()
    monkeypatch.setattr(Polisher, "loss", real)
    resumed = Polisher(_cfg(data, cm, tmp_path / "run")).run()
    a, b = load_file(str(ref / "model.safetensors")), load_file(str(resumed / "model.safetensors"))
    assert all(torch.equal(a[k], b[k]) for k in a)
    pairs = tmp_path / "run" / "round1" / PAIRS_FILE
    stamp = pairs.stat().st_mtime_ns
    Polisher(_cfg(data, cm, tmp_path / "run", rounds=2)).run()  # round 1 is read back, round 2 drawn anew
    assert pairs.stat().st_mtime_ns == stamp and (tmp_path / "run" / "round2" / "model").is_dir()
    with pytest.raises(InputError, match="other settings"):
        Polisher(_cfg(data, cm, tmp_path / "run", lr=1e-3)).run()


def test_polish_refuses_a_teacher_and_bad_settings_in_one_line(data, tmp_path, capsys):
    teacher = tmp_path / "teacher"
    tiny_model("teacher").save_pretrained(teacher)
    with pytest.raises(InputError, match="needs a consistency model"):
        Polisher(_cfg(data, teacher, tmp_path / "out"))
    command = ["train", "polish", "--model", str(teacher), "--out", str(tmp_path / "o"), "--format", "grasps"]
    for option, value, says in (
        ("--keep", "0", "keep"),
        ("--step-counts", "4,x", "--step-counts"),
        ("--step-counts", "0", "step counts"),
        ("--rounds", "1", "consistency model"),
    ):
        assert main([*command, "--root", str(data), option, value]) == 2
        assert says in one_line_error(capsys)
    assert not (tmp_path / "o").exists()  # refused before anything was written


def test_a_polished_model_exports_with_a_card_that_says_how_it_was_polished(data, cm, tmp_path):
    from evograsp.training.export import export_model

    run = tmp_path / "run"
    Polisher(_cfg(data, cm, run)).run()
    out = export_model(run, tmp_path / "shipped", "evograsp train polish --model cm --out run")
    card = (out / "MODEL_CARD.md").read_text()
    assert "polished" in card and "8 chains an object for each of 2, 1 steps" in card and "loss_points" in card
    assert GraspModel.from_pretrained(out).config.kind == "consistency"


def test_fresh_starts_over_and_removes_only_what_a_polishing_wrote(data, cm, tmp_path):
    run = tmp_path / "run"
    Polisher(_cfg(data, cm, run)).run()
    (run / "notes.txt").write_text("mine\n")
    Polisher(_cfg(data, cm, run, lr=1e-3)).run(fresh=True)  # other settings: allowed after a fresh start
    assert (run / "notes.txt").read_text() == "mine\n"
    assert PolishConfig.from_dict(json.loads((run / "polish_config.json").read_text())).lr == 1e-3
