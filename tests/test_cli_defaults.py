"""Where the commands look for what they are not given: the data roots only in EVOGRASP_DATA, the
benchmarks' extra checkpoints in ./bench/checkpoints (never the source tree); and what sampling refuses."""

from __future__ import annotations

import pytest

from evograsp.errors import InputError


def test_data_roots_come_from_evograsp_data_only(tmp_path, monkeypatch):
    from evograsp.paths import data_roots, find_data

    (tmp_path / "shared" / "data" / "MultiDex_UR").mkdir(parents=True)
    (tmp_path / "here").mkdir()
    monkeypatch.chdir(tmp_path / "here")
    monkeypatch.delenv("EVOGRASP_DATA", raising=False)
    assert data_roots() == [] and find_data("MultiDex_UR") is None  # no hidden ../shared/data
    monkeypatch.setenv("EVOGRASP_DATA", f"{tmp_path / 'missing'}:{tmp_path / 'shared' / 'data'}")
    assert data_roots() == [(tmp_path / "shared" / "data").resolve()]
    assert find_data("MultiDex_UR") == (tmp_path / "shared" / "data" / "MultiDex_UR").resolve()


def test_bench_extra_checkpoints_are_given_or_in_the_current_directory(tmp_path, monkeypatch, capsys):
    from evograsp.commands.bench_cmd import _extra_model

    monkeypatch.chdir(tmp_path)
    assert _extra_model("table2", None, ("table1",)) is None and capsys.readouterr().out == ""  # not asked for: silent
    assert _extra_model("table2", None, ("table2",)) is None
    line = capsys.readouterr().out.strip()
    assert line.startswith("table2 skipped:") and "--cm-plain" in line and "\n" not in line
    (tmp_path / "bench" / "checkpoints" / "cm_degraded").mkdir(parents=True)
    assert str(_extra_model("degraded", None, ("degraded",))) == "bench/checkpoints/cm_degraded"
    assert _extra_model("degraded", tmp_path / "mine", ("degraded",)) == tmp_path / "mine"  # given: that one


def test_sampling_refuses_what_the_model_cannot_use():
    from evograsp.sampling import check_sampling
    from tiny import tiny_config

    teacher, cm = tiny_config("teacher"), tiny_config("consistency")
    for solver in ("auto", "ddpm", "ddim"):
        check_sampling(teacher, 100, solver)
    check_sampling(cm, 8)
    with pytest.raises(InputError, match="consistency model samples with its own"):
        check_sampling(cm, 4, "ddpm")
    with pytest.raises(InputError, match="between 1 and 100"):
        check_sampling(teacher, 101)
    with pytest.raises(InputError, match="unknown solver"):
        check_sampling(teacher, 4, "euler")


def test_the_sampling_defaults_are_written_once_and_shared_by_library_command_demo_and_evolution(tmp_path):
    """``GraspSampler(model)``, ``evograsp grasp``, the demo and evolution's held-out evaluation read one
    set of sampling defaults (sampling.defaults.SAMPLING); evolution fixes only its own projection and
    no over-sampling (its recorded numbers), and its training rounds never over-sample."""
    import inspect

    from evograsp.commands.grasp_cmd import grasp
    from evograsp.demo.run import DemoConfig
    from evograsp.evolution import EvolveConfig, Evolver
    from evograsp.sampling import RAW_SAMPLING, SAMPLING, GraspSampler, SamplingConfig, sampling_defaults
    from tiny import tiny_model

    assert SamplingConfig() == SAMPLING and (SAMPLING.project_steps, SAMPLING.oversample) == (20, 3)
    assert RAW_SAMPLING == SAMPLING.replace(project_steps=0, oversample=1) == SamplingConfig.raw()
    # the library
    model = tiny_model("consistency")
    assert GraspSampler(model).config is SAMPLING and GraspSampler.raw(model).config == RAW_SAMPLING
    assert GraspSampler(model, oversample=1).config == SAMPLING.replace(oversample=1)
    with pytest.raises(TypeError):
        GraspSampler(model, object())  # the second argument is the config (hand= is keyword-only)
    # the command line: every sampling option's default is the config's
    opts = {k: p.default.default for k, p in inspect.signature(grasp).parameters.items()}
    assert opts["steps"] == SAMPLING.steps and opts["no_guidance"] == (not SAMPLING.guided)
    assert opts["solver"] == SAMPLING.solver and opts["refine"] == SAMPLING.refine_steps
    # the post-processing's: the --hand's own (sampling_defaults; the ShadowHand's are SAMPLING's)
    assert opts["project"] is None and opts["oversample"] is None and sampling_defaults("shadow") is SAMPLING
    assert opts["ranking"] == SAMPLING.ranking
    # the demo: its student's default pipeline is the config, and it is among the pipelines it judges and times
    cfg = DemoConfig()
    assert cfg.sampling() == SAMPLING
    assert (SAMPLING.label("CM"), "cm", SAMPLING) in cfg.pipelines()
    # evolution: the held-out evaluation's settings are the shared ones but for its projection and k = 1
    evo = EvolveConfig()
    assert evo.eval_sampling() == SAMPLING.replace(project_steps=evo.project, oversample=1)
    assert evo.round_sampling() == evo.eval_sampling() and EvolveConfig(explore=0.5).round_sampling().oversample == 1
    model.save_pretrained(tmp_path / "base")
    ev = Evolver(tmp_path / "base", [], None, EvolveConfig(rounds=1, num=2, steps=2, explore=0.5), tmp_path / "run")
    assert ev.sampler.config == ev.cfg.eval_sampling() and ev.explorer.config == ev.cfg.round_sampling()
