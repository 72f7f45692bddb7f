"""``evograsp bench``'s machinery on tiny models and a primitive object: every table gets its rows,
JSON, markdown and plot; ``--only`` runs add up in results.md; the CLI refuses unknown names."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from evograsp.benchmarks import generation, suite
from evograsp.cli import main
from evograsp.evolution.config import EvolveConfig
from evograsp.objects import load_object
from tiny import judged, tiny_model, write_meshes


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    d = tmp_path_factory.mktemp("bench_models")
    tiny_model("teacher").save_pretrained(d / "teacher")
    tiny_model("consistency", seed=1).save_pretrained(d / "cm")
    tiny_model("consistency", seed=2).save_pretrained(d / "plain")
    return d


@pytest.fixture(scope="module")
def objects(tmp_path_factory):
    return [load_object(p) for p in write_meshes(tmp_path_factory.mktemp("bench_meshes"))[:1]]


@pytest.mark.slow
def test_table1_rows_metrics_and_speedup(models, objects, tmp_path):
    data = generation.table1(
        str(models / "teacher"), str(models / "cm"), objects, tmp_path, num=2, workers=1, teacher_steps=3
    )
    names = [r["name"] for r in data["rows"]]
    assert names[:2] == ["teacher DDPM-3 guided", "teacher DDPM-3 unguided"]
    assert [n for n in names if n.startswith("CM-") and "project" not in n] == [
        f"CM-{k} {m}" for m in ("guided", "unguided") for k in (1, 2, 4, 8)
    ]
    assert any("project" in n for n in names) and len(names) == 12
    for r in data["rows"]:
        assert 0.0 <= r["suc6"] <= r["suc1"] <= 1.0 and r["pen_mm"] >= 0.0 and r["time_per_object_s"] > 0.0
        assert set(r["objects"]) == {objects[0].name}
    md = (tmp_path / "table1.md").read_text()
    assert md.count("\n|") >= 13 and "speed-up" in md and "1.0×" in md  # the reference row against itself
    assert json.loads((tmp_path / "table1.json").read_text())["reference_row"] == names[0]
    assert (tmp_path / "table1.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_pipelines_reports_raw_network_default_and_teacher_side_by_side(models, objects, tmp_path, monkeypatch):
    from evograsp.benchmarks import pipelines
    from evograsp.sampling import RAW_SAMPLING, SAMPLING

    # `evograsp bench --only pipelines --quick`'s path, on the tiny models (and a teacher of 3 steps)
    monkeypatch.setattr(suite, "multidex_test_objects", lambda root, limit: objects)
    monkeypatch.setattr(suite.Sizes, "of", staticmethod(lambda quick: suite.Sizes(1, 2, 1, 1, 1, 2, 3)))
    m = suite.Models(str(models / "teacher"), str(models / "cm"))
    suite.run(m, tmp_path, quick=True, only=("pipelines",), workers=1)
    data = json.loads((tmp_path / "pipelines.json").read_text())
    assert data["benchmark"] == "pipelines" and data["objects"] == [objects[0].name] and data["grasps_per_object"] == 2
    rows = data["rows"]
    assert [r["name"] for r in rows] == [
        "CM-4 guided (raw)",
        "CM-1 (raw)",
        f"{SAMPLING.label('CM')} (default)",
        "teacher DDPM-3 guided (raw)",
        f"{SAMPLING.label('CM')}, contact-gap ranking",  # the ShadowHand's default ranks by its critic
    ]
    assert [r["model"] for r in rows] == ["cm", "cm", "cm", "teacher", "cm"]
    assert data["reference_row"] == rows[3]["name"]
    assert [r["ranking"] for r in rows] == [None, None, "critic", None, "contact gap"]
    assert rows[4]["config"] == SAMPLING.replace(ranking="contact").to_dict()
    assert rows[0]["config"] == RAW_SAMPLING.to_dict() and rows[2]["config"] == SAMPLING.to_dict()
    assert rows[1]["config"]["steps"] == 1 and rows[3]["config"] == RAW_SAMPLING.replace(steps=3).to_dict()
    for r in rows:
        assert {"suc6", "suc1", "pen_mm", "diversity", "time_per_object_s", "speed_vs_teacher", "objects"} <= set(r)
        assert 0.0 <= r["suc6"] <= r["suc1"] <= 1.0 and r["pen_mm"] >= 0.0 and r["time_per_object_s"] > 0.0
        assert r["speed_vs_teacher"] == pytest.approx(rows[3]["time_per_object_s"] / r["time_per_object_s"])
    md = (tmp_path / "pipelines.md").read_text()
    assert all(r["name"] in md for r in rows) and "s / 2 grasps" in md and "× teacher" in md and "1.0×" in md
    assert "Pipelines" in (tmp_path / "results.md").read_text()
    # the time reported is the sampler's own, for the very call whose grasps were judged
    calls = []
    real = pipelines.GraspSampler.sample

    def spy(self, *a, **kw):
        res = real(self, *a, **kw)
        calls.append((self.config, res.seconds))
        return res

    monkeypatch.setattr(pipelines.GraspSampler, "sample", spy)
    again = pipelines.pipelines(
        str(models / "teacher"), str(models / "cm"), objects, tmp_path, num=2, workers=1, teacher_steps=3
    )
    timed = calls[len(again["rows"]) :]  # after one warm-up call per pipeline
    for r in again["rows"]:
        assert [t for c, t in timed if c.to_dict() == r["config"]] == [r["time_per_object_s"]]


@pytest.mark.slow
def test_only_runs_add_up_and_unknown_names_are_refused(models, objects, tmp_path, monkeypatch):
    monkeypatch.setattr(suite, "multidex_test_objects", lambda root, limit: objects)
    m = suite.Models(str(models / "teacher"), str(models / "cm"), str(models / "plain"))
    suite.run(m, tmp_path, quick=True, only=("table2",), workers=1)
    suite.run(m, tmp_path, quick=True, only=("steps",), workers=1)
    results = (tmp_path / "results.md").read_text()
    assert "Table 2" in results and "Fig. 7" in results and "![steps](steps_curve.png)" in results
    assert (tmp_path / "steps_curve.png").stat().st_size > 1000 and (tmp_path / "table2.png").stat().st_size > 1000
    assert "![table2](table2.png)" in results
    t2 = json.loads((tmp_path / "table2.json").read_text())
    assert [r["name"] for r in t2["rows"]][:4] == [
        "CM only",
        "+ PGD (physics in distillation)",
        "+ PGS (physics-guided sampling)",
        "+ PGD + PGS",
    ]
    assert len((tmp_path / "runs.jsonl").read_text().splitlines()) == 2
    assert main(["bench", "--only", "table9", "--out", str(tmp_path)]) == 2
    assert main(["bench", "--only", "evolution", "--evolution-steps", "1", "--out", str(tmp_path)]) == 2
    assert main(["bench", "--only", "evolution", "--rounds", "0", "--out", str(tmp_path)]) == 2


def test_plots_redraw_from_the_result_json(tmp_path):
    from evograsp.benchmarks.plots import plot_all

    logs = {
        o: [{"round": r, "eval_suc6": 0.5 + 0.1 * r * k, "eval_pen_mm": 5.0 - r} for r in range(3)]
        for k, o in enumerate("ab")
    }
    evo = {"benchmark": "evolution", "per_object": logs, "suc6": [0.5, 0.55, 0.6], "pen_mm": [5.0, 4.0, 3.0]}
    hyper = {
        "rounds": 2,
        "rows": [{"K": 4, "beta": b, "n_ft": 1, "suc6_gain": g} for b, g in ((0.1, 0.05), (1.0, -0.02))],
    }
    (tmp_path / "evolution.json").write_text(json.dumps(evo))
    (tmp_path / "hyperparameters.json").write_text(json.dumps(hyper))
    drawn = plot_all(tmp_path)
    assert sorted(p.name for p in drawn) == ["evolution.png", "hyperparameters.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in drawn)


def test_degraded_is_judged_against_the_original_line_and_a_stored_curve_is_reused(tmp_path):
    from evograsp.benchmarks.degraded import compare_degraded
    from evograsp.benchmarks.evolution_curve import stored_curve
    from evograsp.evolution import EvolveConfig
    from evograsp.sim import get_protocol

    cfg = EvolveConfig(rounds=2)
    original = {
        "suc6": [0.6, 0.62, 0.65],
        "pen_mm": [7.0, 7.1, 7.2],
        "config": json.loads(json.dumps(cfg.to_dict())),
        "objects": ["a"],
        "protocol": get_protocol().version,  # a stored curve is reused only if judged by the current protocol
    }
    degraded = compare_degraded({"suc6": [0.4, 0.55, 0.63], "pen_mm": [8.0, 7.5, 7.4]}, original, tmp_path)
    assert degraded["ends_above_original_start"] and not degraded["ends_above_original_evolved"]
    assert json.loads((tmp_path / "degraded.json").read_text())["original_start"] == 0.6
    assert (tmp_path / "degraded_vs_original.png").read_bytes()[:4] == b"\x89PNG"
    (tmp_path / "evolution.json").write_text(json.dumps(original))
    obj = type("O", (), {"name": "a"})()
    assert stored_curve(tmp_path, "evolution", cfg, [obj])["suc6"] == original["suc6"]
    assert stored_curve(tmp_path, "evolution", EvolveConfig(rounds=3), [obj]) is None  # another configuration
    assert stored_curve(tmp_path, "evolution", cfg, [type("O", (), {"name": "b"})()]) is None  # other objects
    assert stored_curve(tmp_path, "evolution", cfg, [obj], protocol="v1") is None  # judged by another protocol


@pytest.mark.slow
def test_quick_evolution_and_degraded_runs_reuse_the_stored_curve(models, objects, tmp_path, monkeypatch):
    monkeypatch.setattr(suite, "multidex_test_objects", lambda root, limit: objects)
    m = suite.Models(str(models / "teacher"), str(models / "cm"), cm_degraded=str(models / "plain"))
    seed3 = EvolveConfig(seed=3)
    suite.run(m, tmp_path, seed3, quick=True, only=("evolution",), workers=1, evolution_objects="multidex")
    evo = json.loads((tmp_path / "evolution.json").read_text())
    assert evo["config"]["seed"] == 3 and len(evo["suc6"]) == 3  # round 0 + 2 quick rounds
    log = tmp_path / "evolution" / objects[0].name / "evolve.jsonl"
    stamp = log.stat().st_mtime_ns
    suite.run(m, tmp_path, seed3, quick=True, only=("degraded",), workers=1, evolution_objects="multidex")
    assert log.stat().st_mtime_ns == stamp  # the original's curve was read back, not run again
    deg = json.loads((tmp_path / "degraded.json").read_text())
    assert deg["original_suc6"] == evo["suc6"] and "ends_above_original_start" in deg
    assert "degraded_vs_original.png" in (tmp_path / "results.md").read_text()


@pytest.mark.slow
def test_dataset_mode_evolves_one_adapter_and_reports_each_object(models, tmp_path, monkeypatch):
    objs = [load_object(p) for p in write_meshes(tmp_path / "meshes")[:2]]
    monkeypatch.setattr(suite, "multidex_test_objects", lambda root, limit: objs)
    m = suite.Models(str(models / "teacher"), str(models / "cm"))
    suite.run(
        m,
        tmp_path,
        EvolveConfig(mode="dataset", target="endpoint", reference="previous", kl=1.0),
        quick=True,
        only=("evolution",),
        workers=1,
        evolution_objects="multidex",
    )
    evo = json.loads((tmp_path / "evolution.json").read_text())
    assert evo["mode"] == "dataset" and list(evo["per_object"]) == [o.name for o in objs]
    assert (
        evo["config"]["target"] == "endpoint"
        and evo["config"]["reference"] == "previous"
        and evo["config"]["kl"] == 1.0
    )
    assert [p.name for p in (tmp_path / "evolution").iterdir()] == ["dataset"]  # one run, one adapter
    log = tmp_path / "evolution" / "dataset" / "evolve.jsonl"
    shared = [json.loads(line) for line in log.read_text().splitlines()]
    for r, rec in enumerate(shared):  # each object's held-out means, and the curve is their mean
        per = [evo["per_object"][o.name][r]["eval_suc6"] for o in objs]
        assert per == [rec["eval_objects"][o.name]["suc6"] for o in objs]
        assert evo["suc6"][r] == pytest.approx(sum(per) / 2)
    assert main(["bench", "--out", str(tmp_path / "x"), "--evolution-mode", "pooled"]) == 2
    assert main(["bench", "--out", str(tmp_path / "x"), "--evolution-target", "final"]) == 2
    assert main(["bench", "--out", str(tmp_path / "x"), "--evolution-reference", "ema"]) == 2
    assert main(["bench", "--out", str(tmp_path / "x"), "--evolution-kl", "-1"]) == 2
    assert main(["bench", "--out", str(tmp_path / "x"), "--evolution-lr-rule", "cosine"]) == 2


@pytest.mark.slow
def test_region_benchmark_reports_touching_and_success_per_round(models, tmp_path, monkeypatch):
    objs = [load_object(p) for p in write_meshes(tmp_path / "meshes")[:1]]
    monkeypatch.setattr(suite, "multidex_test_objects", lambda root, limit: objs)
    m = suite.Models(str(models / "teacher"), str(models / "cm"))
    suite.run(
        m,
        tmp_path,
        EvolveConfig(reference="previous", kl=1.0, lr_rule="paper", lr=1e-3),
        quick=True,
        only=("region",),
        workers=1,
        evolution_objects="multidex",
    )
    reg = json.loads((tmp_path / "region.json").read_text())
    assert reg["config"]["reference"] == "previous" and reg["config"]["kl"] == 1.0
    assert reg["config"]["lr_rule"] == "paper" and reg["config"]["lr"] == 1e-3
    assert len(reg["touching"]) == len(reg["suc6"]) == 3  # round 0 + 2 quick rounds
    assert all(0.0 <= v <= 1.0 for v in reg["touching"] + reg["suc6"])
    assert reg["touching_drop_relative"] == pytest.approx(1 - reg["touching"][-1] / max(reg["touching"][0], 1e-9))
    centre, radius = reg["regions"][objs[0].name]["centre"], reg["regions"][objs[0].name]["radius"]
    assert len(centre) == 3 and radius == pytest.approx(0.025)
    # each training round logs its batch's touching share; the goal (holds, avoids the region) excludes it
    rounds = reg["per_object"][objs[0].name][1:]
    assert rounds and all(0.0 <= r["touching"] <= 1.0 and r["goal_rate"] <= 1.0 - r["touching"] + 1e-6 for r in rounds)
    assert (tmp_path / "region.png").is_file()


def test_hyperparameter_rows_record_the_settings_they_share(models, objects, tmp_path):
    from evograsp.benchmarks.hyper import hyperparameter_table
    from evograsp.evolution import EvolveConfig

    base = EvolveConfig(rounds=1, num=4, eval_num=4, pull=0.0, kl=0.5)
    data = hyperparameter_table(str(models / "cm"), objects[:1], tmp_path, base, grid=((2, 0.1, 1),), workers=1)
    assert [(r["K"], r["beta"], r["n_ft"]) for r in data["rows"]] == [(2, 0.1, 1)]
    stored = json.loads((tmp_path / "hyperparameters.json").read_text())
    assert stored["config"]["pull"] == 0.0 and stored["config"]["kl"] == 0.5  # what a row does not say


def _round_records(folder: Path) -> list[dict]:
    """Every training round's record under ``folder`` (each run folder's evolve.jsonl, round 0 left out)."""
    lines = [json.loads(x) for log in sorted(folder.rglob("evolve.jsonl")) for x in log.read_text().splitlines()]
    return [r for r in lines if r["round"] > 0]


def test_the_hyper_benchmark_labels_by_its_configuration_and_records_the_mode_inside_it(
    models, objects, tmp_path, monkeypatch
):
    import evograsp.sim
    from evograsp.benchmarks.hyper import hyperparameter_table
    from evograsp.evolution import EvolveConfig

    # a judge under which every grasp holds: a batch's preferred count is then exactly the source's top k
    monkeypatch.setattr(evograsp.sim, "evaluate_object", lambda obj, poses, **kw: judged(len(poses)))
    base = EvolveConfig(rounds=2, num=4, eval_num=2, labels="top-k", top_k=1, mode="dataset")
    data = hyperparameter_table(str(models / "cm"), objects[:1], tmp_path, base, grid=((2, 0.1, 1),), workers=1)
    rounds = _round_records(tmp_path / "hyper")
    assert len(rounds) == 2 and all(r["preferred"] == 1 and r["not_preferred"] == 3 for r in rounds)
    stored = json.loads((tmp_path / "hyperparameters.json").read_text())
    assert stored["mode"] == stored["config"]["mode"] == data["config"]["mode"] == "dataset"
    assert (stored["config"]["labels"], stored["config"]["top_k"]) == ("top-k", 1)


def test_the_suite_hands_the_evolution_mode_and_label_options_to_the_benchmarks_in_the_configuration(
    models, objects, tmp_path, monkeypatch
):
    from evograsp.benchmarks import hyper

    got = {}
    monkeypatch.setattr(suite, "multidex_test_objects", lambda root, limit: objects)
    monkeypatch.setattr(hyper, "hyperparameter_table", lambda cm, objs, out, base, **kw: got.update(base=base))
    m = suite.Models(str(models / "teacher"), str(models / "cm"))
    suite.run(
        m,
        tmp_path,
        EvolveConfig(mode="dataset", labels="top-k", top_k=1, depth_weight=0.3),
        quick=True,
        only=("hyper",),
        workers=1,
    )
    cfg = got["base"]
    assert (cfg.mode, cfg.labels, cfg.top_k, cfg.depth_weight) == ("dataset", "top-k", 1, 0.3)


@pytest.mark.slow
def test_generalization_judges_each_set_with_both_judges_and_times_the_teacher(models, objects, tmp_path, monkeypatch):
    import torch

    from evograsp.benchmarks import generalization
    from evograsp.data.format import GraspSet, ObjectRef

    ref = ObjectRef(objects[0].name, objects[0].source, 1.0)
    gt = GraspSet(
        generation.GraspSampler.raw(generation.GraspModel.from_pretrained(str(models / "cm")))
        .sample(objects[0], 2, steps=1, guided=False)
        .poses,
        torch.zeros(2, dtype=torch.long),
        [ref],
    )
    real = generalization.object_sets
    monkeypatch.setattr(
        generalization,
        "object_sets",
        lambda root, dgn, heldout, multidex: {
            "procedural-heldout": real(None, None, heldout, 0)["procedural-heldout"],
            "multidex-test": ([ref], gt),
        },
    )
    data = generalization.generalization(
        str(models / "cm"), str(models / "teacher"), tmp_path, num=2, workers=1, heldout=1, project=2, teacher_steps=3
    )
    assert list(data["sets"]) == ["procedural-heldout", "multidex-test"]
    assert data["sets"]["procedural-heldout"]["objects"] == ["proc-heldout-0000-box"]
    assert data["protocol"] == "v3" and data["judges"] == ["v3", "v2", "v1"]  # the default, then the earlier two
    for row in data["sets"].values():
        for judge in ("v3", "v2", "v1"):
            assert 0.0 <= row[judge]["suc6"] <= row[judge]["suc1"] <= 1.0 and row[judge]["time_per_object_s"] > 0
    assert "ground_truth" in data["sets"]["multidex-test"] and "ground_truth" not in data["sets"]["procedural-heldout"]
    # the unseen mean is over the sets outside training only
    assert data["unseen"]["sets"] == ["procedural-heldout"]
    assert data["unseen"]["v3"]["suc6"] == data["sets"]["procedural-heldout"]["v3"]["suc6"]
    t = data["timing"]
    assert t["teacher_steps"] == 3
    assert t["speedup"] == pytest.approx(t["teacher_time_per_object_s"] / t["cm_time_per_object_s"])
    md = (tmp_path / "generalization.md").read_text()
    assert "unseen (mean of sets)" in md and "speed-up" in md


def test_the_evolution_curve_matches_records_by_round_not_by_their_place_in_the_log():
    from evograsp.benchmarks.evolution import mean_curve

    def log(values):
        return [{"round": r, "eval_suc6": v} for r, v in enumerate(values)]

    ordered = {"a": log([0.1, None, 0.5]), "b": log([0.3, None, 0.7])}
    resumed = {"a": [ordered["a"][0], ordered["a"][2], ordered["a"][1]], "b": ordered["b"]}  # round 2 logged early
    assert mean_curve(resumed, "eval_suc6")[2] == pytest.approx(0.6)
    assert mean_curve(resumed, "eval_suc6")[::2] == mean_curve(ordered, "eval_suc6")[::2]


@pytest.mark.slow
def test_another_hands_pipelines_land_beside_the_shadowhands_not_over_them(objects, tmp_path, monkeypatch):
    from evograsp.benchmarks import pipelines

    for kind, seed in (("teacher", 0), ("consistency", 1)):
        tiny_model(kind, seed=seed, hand="allegro").save_pretrained(tmp_path / "m" / kind)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "pipelines.json").write_text('{"hand": "shadow"}')
    m = tmp_path / "m"
    data = pipelines.pipelines(
        str(m / "teacher"), str(m / "consistency"), objects, tmp_path / "out", num=2, workers=1, teacher_steps=3
    )
    assert data["hand"] == "allegro"
    assert json.loads((tmp_path / "out" / "pipelines_allegro.json").read_text())["hand"] == "allegro"
    assert json.loads((tmp_path / "out" / "pipelines.json").read_text()) == {"hand": "shadow"}
