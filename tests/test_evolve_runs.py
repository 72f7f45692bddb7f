"""hpo.runs: which objects share an adapter and where each run's folder is, for the command and the
benchmarks alike; the mode is a setting, checked with the others."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
import trimesh

from evograsp.errors import InputError
from evograsp.hpo import CallablePreference, EvolveConfig, evolve_runs, plan_runs
from evograsp.objects import object_from_mesh
from tiny import tiny_model

A, B = SimpleNamespace(name="a"), SimpleNamespace(name="b")


def folders(plans) -> list[tuple[list[str], Path]]:
    return [([o.name for o in p.objects], p.folder) for p in plans]


def test_run_folders_of_the_command_and_of_the_benchmarks():
    out = Path("out")
    # the command: a single run is the folder itself, several runs one sub-folder per object
    assert folders(plan_runs([A], "per-object", out)) == [(["a"], out)]
    assert folders(plan_runs([A, B], "per-object", out)) == [(["a"], out / "a"), (["b"], out / "b")]
    assert folders(plan_runs([A, B], "dataset", out)) == [(["a", "b"], out)]
    # the benchmarks (nested): every run in a sub-folder, the shared one in out/dataset
    assert folders(plan_runs([A], "per-object", out, nested=True)) == [(["a"], out / "a")]
    assert folders(plan_runs([A, B], "dataset", out, nested=True)) == [(["a", "b"], out / "dataset")]
    assert plan_runs([A, B], "dataset", out)[0].name == "a, b"


def test_the_mode_is_a_checked_setting():
    assert EvolveConfig().mode == "per-object" and EvolveConfig(mode="dataset").to_dict()["mode"] == "dataset"
    with pytest.raises(InputError, match="mode must be per-object or dataset"):
        EvolveConfig(mode="pooled")


def test_evolve_runs_runs_every_plan_and_fresh_starts_over(tmp_path):
    base = tmp_path / "cm"
    tiny_model("consistency").save_pretrained(base)
    objs = [
        object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.08)), "box"),
        object_from_mesh(trimesh.creation.box((0.05, 0.05, 0.05)), "cube"),
    ]
    pref = CallablePreference(lambda o, p: torch.where(p[:, 0] > 0, 1, -1))
    cfg = EvolveConfig(rounds=1, num=4, steps=2, guided=False)
    plans = plan_runs(objs, cfg.mode, tmp_path / "runs")
    results = evolve_runs(base, plans, cfg, lambda plan: pref)
    assert [r.plan.folder.name for r in results] == ["box", "cube"]
    assert all([rec["round"] for rec in r.records] == [0, 1] for r in results)
    assert all((r.plan.folder / "evolution.png").is_file() for r in results)
    stale = plans[0].folder / "stale"
    stale.write_text("")
    evolve_runs(base, plans[:1], cfg, lambda plan: pref, fresh=True)
    assert not stale.exists() and (plans[0].folder / "rounds" / "round_001").is_dir()
