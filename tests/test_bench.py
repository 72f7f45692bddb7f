"""``evograsp bench``'s machinery on tiny models and a primitive object: every table gets its rows,
JSON, markdown and plot; ``--only`` runs add up in results.md; the CLI refuses unknown names."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from tiny import tiny_model, write_meshes  # noqa: E402

from evograsp.benchmarks import generation, suite  # noqa: E402
from evograsp.cli import main  # noqa: E402
from evograsp.objects import load_object  # noqa: E402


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


def test_table1_rows_metrics_and_speedup(models, objects, tmp_path):
    data = generation.table1(str(models / "teacher"), str(models / "cm"), objects, tmp_path, num=2, workers=1,
                             teacher_steps=3)  # fmt: skip
    names = [r["name"] for r in data["rows"]]
    assert names[:2] == ["teacher DDPM-3 guided", "teacher DDPM-3 unguided"]
    assert [n for n in names if n.startswith("CM-") and "refine" not in n] == [
        f"CM-{k} {m}" for m in ("guided", "unguided") for k in (1, 2, 4, 8)]  # fmt: skip
    assert any("refine" in n for n in names) and len(names) == 12
    for r in data["rows"]:
        assert 0.0 <= r["suc6"] <= r["suc1"] <= 1.0 and r["pen_mm"] >= 0.0 and r["time_per_object_s"] > 0.0
        assert set(r["objects"]) == {objects[0].name}
    md = (tmp_path / "table1.md").read_text()
    assert md.count("\n|") >= 13 and "speed-up" in md and "1.0×" in md  # the reference row against itself
    assert json.loads((tmp_path / "table1.json").read_text())["reference_row"] == names[0]


def test_only_runs_add_up_and_unknown_names_are_refused(models, objects, tmp_path, monkeypatch):
    monkeypatch.setattr(suite, "test_objects", lambda root, limit: objects)
    m = suite.Models(str(models / "teacher"), str(models / "cm"), str(models / "plain"))
    suite.run(m, tmp_path, quick=True, only=("table2",), workers=1)
    suite.run(m, tmp_path, quick=True, only=("steps",), workers=1)
    results = (tmp_path / "results.md").read_text()
    assert "Table 2" in results and "Fig. 7" in results and "![steps](steps_curve.png)" in results
    assert (tmp_path / "steps_curve.png").stat().st_size > 1000
    t2 = json.loads((tmp_path / "table2.json").read_text())
    assert [r["name"] for r in t2["rows"]][:4] == ["CM only", "+ PGD (physics in distillation)",
                                                   "+ PGS (physics-guided sampling)", "+ PGD + PGS"]  # fmt: skip
    assert len((tmp_path / "runs.jsonl").read_text().splitlines()) == 2
    assert main(["bench", "--only", "table9", "--out", str(tmp_path)]) == 2
