"""evolution.runs: which objects share an adapter and where each run's folder is, for the command and the
benchmarks alike; the mode is a setting, checked with the others."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
import trimesh

from evograsp.errors import InputError
from evograsp.evolution import CallablePreference, EvolveConfig, evolve_runs, plan_runs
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


def test_evolve_on_a_table_records_it_and_labels_with_the_tabletop_test(tmp_path, monkeypatch, capsys):
    import evograsp.sim
    from evograsp.cli import main
    from evograsp.jsonio import read_json
    from evograsp.objects import load_object
    from tiny import write_meshes

    base = tmp_path / "cm"
    tiny_model("consistency").save_pretrained(base)
    mesh = write_meshes(tmp_path / "meshes")[0]
    real, judged = evograsp.sim.evaluate_object, []

    def spy(obj, poses, **kw):
        res = real(obj, poses, **kw)
        judged.append((res.protocol.version, res.table))
        return res

    monkeypatch.setattr(evograsp.sim, "evaluate_object", spy)
    args = [
        "evolve",
        "--mesh",
        str(mesh),
        "--model",
        str(base),
        "--rounds",
        "1",
        "--num",
        "2",
        "--steps",
        "2",
        "--project",
        "0",
    ]
    assert main([*args, "--no-eval", "--table", "--out", str(tmp_path / "run")]) == 0
    cfg = read_json(tmp_path / "run" / "evolve_config.json")
    low = float(load_object(mesh).mesh.vertices[:, 2].min())
    assert (cfg["table"], cfg["table_height"]) == (True, None)
    assert judged == [("v3-table", pytest.approx(low))]  # round 1's labels: the object resting on the table
    # a height the object would stand inside, or a height without a table: one line, nothing written
    assert main([*args, "--table", "--table-height", "0.5", "--out", str(tmp_path / "in")]) == 2
    assert "inside the table" in capsys.readouterr().err and not (tmp_path / "in").exists()
    assert main([*args, "--table-height", "-0.5", "--out", str(tmp_path / "no")]) == 2
    assert "needs table (--table)" in capsys.readouterr().err and not (tmp_path / "no").exists()
    # the option defaults of evolve and label are the config's own
    import inspect

    from evograsp.commands.evolve_cmd import evolve
    from evograsp.commands.label_cmd import build_session, label

    cfg = EvolveConfig()
    assert (cfg.table, cfg.table_height) == (False, None)
    for command in (evolve, label):
        params = inspect.signature(command).parameters
        assert [params[k].default.default for k in ("table", "table_height")] == [cfg.table, cfg.table_height]
    params = inspect.signature(build_session).parameters
    assert [params[k].default for k in ("table", "table_height")] == [cfg.table, cfg.table_height]
