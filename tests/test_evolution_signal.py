"""Issue 18: graded labels from v2's measurements (depth never rewarded), collapse detection with a
roll-back, seeds reported as mean ± SE, and object sets that keep tuning and evaluation apart."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch
import trimesh

from evograsp.errors import InputError
from evograsp.evolution import EvolveConfig, Evolver
from evograsp.evolution.preferences import WORST_SCORE, Labels, SimPreference, graded_preferred, graded_scores
from evograsp.objects import object_from_mesh
from tiny import judged, tiny_model


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    path = tmp_path_factory.mktemp("cm") / "cm"
    tiny_model("consistency").save_pretrained(path)
    return path


@pytest.fixture(scope="module")
def obj():
    return object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.08)), "box")


def test_graded_score_orders_by_how_still_it_holds_and_never_rewards_depth():
    # 0: reference; 1: moves more in one direction; 2: deeper; 3: fails one direction; 4: inadmissible;
    # 5: much deeper but still admissible; 6: drifts in the squeeze
    disp = np.full((7, 6), 1.0)
    disp[1, 0] = 10.0
    dirs = np.ones((7, 6), bool)
    dirs[3, 2] = False
    disp[3, 2] = 30.0
    res = judged(
        7,
        displacement_mm=disp,
        directions=dirs,
        pen_mm=[1.0, 1.0, 3.0, 1.0, 9.0, 4.9, 1.0],
        admissible=[1, 1, 1, 1, 0, 1, 1],
        squeeze_drift_mm=[0, 0, 0, 0, 0, 0, 8.0],
    )
    s = graded_scores(res)
    assert s[0] > s[1] and s[0] > s[3] and s[0] > s[6]
    assert s[0] > s[2] > s[5]  # deeper is never better, all else equal
    assert s[4] == WORST_SCORE and (np.delete(s, 4) > WORST_SCORE).all()
    assert (s <= 1).all()
    # a refused grasp stays worst however still it held
    assert graded_scores(judged(1, valid=[False]))[0] == WORST_SCORE
    assert graded_scores(judged(1, unstable=[True]))[0] == WORST_SCORE


def test_depth_weight_sets_how_much_depth_lowers_a_score_and_never_rewards_it():
    # 0: shallow, moves more; 1: deeper, holds stiller — which ranks first is the depth weight's call
    disp = np.full((2, 6), 1.0)
    disp[0] = 4.0
    res = judged(2, displacement_mm=disp, pen_mm=[0.5, 4.5])
    light, heavy = graded_scores(res, depth_weight=0.0), graded_scores(res, depth_weight=1.0)
    assert light[1] > light[0] and heavy[0] > heavy[1]
    assert np.allclose(graded_scores(res), graded_scores(res, depth_weight=EvolveConfig().depth_weight))
    for w in (0.0, 0.1, 0.5, 1.0):  # deeper is never better, whatever the weight
        s = graded_scores(judged(2, pen_mm=[1.0, 3.0]), depth_weight=w)
        assert s[0] >= s[1]
    pref = SimPreference(top_k=1, rule="graded", depth_weight=1.0)
    assert pref.labels_of(judged(2, displacement_mm=disp, pen_mm=[0.5, 4.5])).labels.tolist() == [1, -1]
    for bad in (lambda: EvolveConfig(depth_weight=-0.1), lambda: SimPreference(depth_weight=-1.0)):
        with pytest.raises(InputError, match="depth_weight"):
            bad()


def test_graded_labels_prefer_the_best_scores_and_reject_failures_and_the_lower_half():
    success = torch.tensor([True, True, True, True, False, True, True, False])
    score = torch.tensor([0.9, 0.2, 0.8, 0.5, 0.95, 0.1, 0.7, -1.0])
    lab = graded_preferred(success, score, k=2)
    assert lab.tolist() == [1, -1, 1, -1, -1, -1, 0, -1]  # a failed grasp is never preferred, whatever its score
    assert graded_preferred(success, score, k=2, bottom=0.0).tolist() == [1, 0, 1, 0, -1, 0, 0, -1]
    pref = SimPreference(top_k=1, rule="graded")
    got = pref.labels_of(judged(3, pen_mm=[2.0, 1.0, 3.0], suc6=[True, True, False]))
    assert got.labels.tolist() == [-1, 1, -1] and "score" in got.info
    # the anchor rule is still there, ranking by depth; an unknown rule is refused
    anchor = SimPreference(top_k=1, rule="top-k")
    assert anchor.labels_of(judged(2, pen_mm=[2.0, 1.0])).labels.tolist() == [-1, 1]
    assert (SimPreference().rule, SimPreference().top_k) == (EvolveConfig().labels, EvolveConfig().top_k)
    with pytest.raises(InputError, match="label rule"):
        SimPreference(rule="depth")


def test_new_settings_are_checked():
    for bad in (dict(labels="x"), dict(top_k=0), dict(project=-1), dict(collapse_lr=0.0), dict(collapse_band=-1)):
        with pytest.raises(InputError):
            EvolveConfig(**bad)


class Falling:
    """Every grasp holds in round 1 and 2, none after: the training batches collapse at round 3."""

    name = "falling"

    def __init__(self, ok_rounds: int = 2):
        self.calls, self.ok_rounds = 0, ok_rounds

    def __call__(self, o, poses):
        self.calls += 1
        n = len(poses)
        held = torch.full((n,), self.calls <= self.ok_rounds)
        labels = torch.where(torch.arange(n) < n // 2, 1, -1)
        return Labels(labels, held, {})


def test_a_collapsed_training_batch_rolls_the_adapter_back_and_lowers_the_lr(base, obj, tmp_path):
    from peft import get_peft_model_state_dict
    from peft.utils import load_peft_weights

    cfg = EvolveConfig(rounds=2, num=8, steps=2, lr=1e-3, guided=False, lr_rule="paper")
    ev = Evolver(base, [obj], Falling(), cfg, tmp_path / "run")
    recs = ev.run()
    assert not any(r.get("collapse") for r in recs[1:])
    ev = Evolver(base, [obj], ev.source, replace(cfg, rounds=3), ev.out)
    # round 3's batch (drawn by round 2's adapter) holds nothing: back to round 1's adapter
    back = ev.roll_back(3)
    assert back == 1
    saved = load_peft_weights(str(ev.folder.round_dir(1) / "adapter"))
    now = get_peft_model_state_dict(ev.model.peft)
    assert all(torch.equal(now[k], saved[k]) for k in saved)
    ev = Evolver(base, [obj], Falling(ok_rounds=0), replace(cfg, rounds=3), ev.out)
    rec = ev.run()[-1]
    assert rec["round"] == 3 and rec["collapse"] and rec["rolled_back_to"] == 1
    assert rec["lr"] == pytest.approx(json.loads((ev.folder.round_dir(2) / "state.json").read_text())["lr"] * 0.5)
    state = json.loads((ev.folder.round_dir(3) / "state.json").read_text())
    assert state["lr"] == pytest.approx(rec["lr"]) and state["first_goal"] == 1.0
    # the headroom rule recomputes the lr every round: a collapse halves its ceiling for the rest of the run
    room = replace(cfg, lr_rule="headroom", rounds=2)
    ev = Evolver(base, [obj], Falling(), room, tmp_path / "headroom")
    ev.run()
    ev = Evolver(base, [obj], Falling(ok_rounds=0), replace(room, rounds=4), ev.out)
    recs = ev.run()
    assert recs[-2]["collapse"] and recs[-2]["round"] == 3
    state = json.loads((ev.folder.round_dir(4) / "state.json").read_text())
    assert state["lr_scale"] == 0.5 ** sum(bool(r.get("collapse")) for r in recs[1:]) <= 0.5


def test_no_collapse_without_a_real_drop_or_with_the_check_off(base, obj, tmp_path):
    cfg = EvolveConfig(rounds=3, num=8, steps=2, guided=False, collapse_band=0)
    recs = Evolver(base, [obj], Falling(ok_rounds=1), cfg, tmp_path / "off").run()
    assert not any(r["collapse"] for r in recs[1:])
    ev = Evolver(
        base, [obj], Falling(ok_rounds=9), EvolveConfig(rounds=3, num=8, steps=2, guided=False), tmp_path / "on"
    )
    assert not ev.collapsed(2, 0.9, 32) and ev.collapsed(2, None, 32) is False
    ev.state["first_goal"] = 0.9
    assert not ev.collapsed(2, 0.85, 32) and ev.collapsed(2, 0.4, 32) and not ev.collapsed(1, 0.0, 32)


def test_seed_summary_reports_mean_standard_error_and_each_seeds_gain():
    from evograsp.benchmarks.evolution import seed_stats, seed_summary

    def logs(curve):
        return {"a": [{"round": r, "eval_suc6": v} for r, v in enumerate(curve)]}

    runs = [(0, logs([0.5, 0.6])), (1, logs([0.5, 0.7])), (2, logs([0.5, 0.8]))]
    out = seed_summary(runs, {"suc6": "eval_suc6"})
    assert out["seeds"] == [0, 1, 2] and out["suc6"] == pytest.approx([0.5, 0.7])
    assert out["suc6_change_per_seed"] == pytest.approx([0.1, 0.2, 0.3])
    assert out["suc6_change_mean"] == pytest.approx(0.2) and out["suc6_change_se"] == pytest.approx(0.1 / 3**0.5)
    assert seed_stats([0.4]) == (0.4, 0.0)


def test_bench_seeds_option():
    from evograsp.commands.bench_cmd import _seeds

    assert _seeds(None, None, False) == [0, 1, 2] and _seeds(None, None, True) == [0]
    assert _seeds("3,4", None, False) == [3, 4] and _seeds(None, 7, False) == [7]
    for bad in ("1,1", "a", ""):
        with pytest.raises(InputError):
            _seeds(bad, None, False)
    with pytest.raises(InputError, match="disagree"):
        _seeds("1,2", 5, False)


def test_tuning_objects_are_never_evaluation_objects():
    from evograsp.benchmarks.evolution_objects import EVALUATION_SET, TUNING_SET
    from evograsp.objects.procedural import procedural_spec
    from evograsp.synth.sources import evaluation_object

    for kind, key in TUNING_SET:
        assert kind in ("multidex-train", "procedural-train")
        name = procedural_spec("train", key).name if kind.startswith("procedural") else key
        assert not evaluation_object(name), name
    kinds = {k for k, _ in EVALUATION_SET}
    assert kinds == {"multidex-test", "dexgraspnet", "procedural-heldout"}
    for kind, key in EVALUATION_SET:
        if kind != "dexgraspnet":
            name = procedural_spec("heldout", key).name if kind.startswith("procedural") else key
            assert evaluation_object(name), name


@pytest.mark.slow
def test_bench_runs_several_seeds_in_one_invocation_and_reports_each(tmp_path, monkeypatch):
    from evograsp.benchmarks import suite
    from evograsp.objects import load_object
    from tiny import write_meshes

    tiny_model("consistency", seed=1).save_pretrained(tmp_path / "cm")
    objs = [load_object(p) for p in write_meshes(tmp_path / "meshes")[:1]]
    monkeypatch.setattr(suite, "multidex_test_objects", lambda root, limit: objs)
    m = suite.Models(str(tmp_path / "cm"), str(tmp_path / "cm"))
    suite.run(
        m,
        tmp_path / "out",
        quick=True,
        only=("evolution",),
        workers=1,
        rounds=1,
        evolution_seeds=(0, 1),
        evolution_objects="multidex",
    )
    evo = json.loads((tmp_path / "out" / "evolution.json").read_text())
    assert evo["seeds"] == [0, 1] and len(evo["suc6_gain_per_seed"]) == 2
    assert evo["suc6_gain"] == pytest.approx(np.mean(evo["suc6_gain_per_seed"]))
    assert len(evo["suc6_se"]) == len(evo["suc6"]) == 2 and set(evo["per_seed"]) == {"0", "1"}
    for s in (0, 1):
        cfg = json.loads(
            (tmp_path / "out" / "evolution" / f"seed_{s}" / objs[0].name / "evolve_config.json").read_text()
        )
        assert cfg["seed"] == s
    assert "per seed" in (tmp_path / "out" / "evolution.md").read_text()
    assert (tmp_path / "out" / "evolution_seeds.png").is_file()
