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
