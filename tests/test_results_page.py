"""docs/RESULTS.md is generated from bench/results' JSON (``evograsp bench --report``): the committed page
is the one the JSON gives, under 300 lines; each target's "met" is computed from the numbers; results of an
earlier protocol are listed, never reported as current."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from evograsp.benchmarks import report
from evograsp.cli import main
from tiny import one_line_error

REPO = Path(__file__).resolve().parents[1]


def _pipelines(raw_suc6: float, raw_pen: float, protocol: str = "v3") -> dict:
    row = {"suc6": 0.5, "pen_mm": 1.0, "diversity": 0.1, "time_per_object_s": 1.0, "speed_vs_teacher": 3.0}
    return {
        "benchmark": "pipelines",
        "protocol": protocol,
        "num_objects": 10,
        "grasps_per_object": 32,
        "rows": [
            {**row, "name": report.RAW, "suc6": raw_suc6, "pen_mm": raw_pen, "speed_vs_teacher": 25.0},
            {**row, "name": "CM-4 guided + project 20, best of 3 (default)"},
            {**row, "name": report.TEACHER, "speed_vs_teacher": 1.0, "diversity": 0.2},
        ],
        "machine": {"python": "3.11", "torch": "2.13.0", "mujoco": "4.0.0"},
    }


def _target(folder: Path, issue: int, start: str) -> report.Target:
    return next(t for t in report.targets(folder) if t.issue == issue and t.what.startswith(start))


def test_the_committed_results_page_is_the_one_bench_results_generates():
    committed = (REPO / "docs" / "RESULTS.md").read_text()
    assert committed == report.render(REPO / "bench" / "results"), (
        "docs/RESULTS.md differs from its JSON: run `evograsp bench --report docs/RESULTS.md --report-only`"
    )


def test_the_results_page_is_under_300_lines_and_names_no_machine_path():
    page = (REPO / "docs" / "RESULTS.md").read_text()
    assert len(page.splitlines()) < 300
    # an absolute path: a "/" that no word, dot or slash precedes, then a name and another "/"
    assert not re.findall(r"(?<![\w.:/])/[A-Za-z_][\w.-]*/", page)
    assert str(REPO) not in page and str(Path.home()) not in page


def test_a_target_is_met_or_missed_as_the_numbers_say(tmp_path):
    (tmp_path / "pipelines.json").write_text(json.dumps(_pipelines(0.70, 2.5)))
    assert _target(tmp_path, 28, "raw CM-4").met is True
    (tmp_path / "pipelines.json").write_text(json.dumps(_pipelines(0.70, 3.5)))  # good rate, too deep
    assert _target(tmp_path, 28, "raw CM-4").met is False
    (tmp_path / "pipelines.json").write_text(json.dumps(_pipelines(0.59, 2.5)))
    t = _target(tmp_path, 28, "raw CM-4")
    assert t.met is False and t.reached.startswith("0.590 ± 0.027")  # the binomial SE of 320 grasps
    assert "| 28    | raw CM-4" in report.render(tmp_path) and "missed" in report.render(tmp_path)
    # the diversity target compares with the teacher's row, here higher
    assert _target(tmp_path, 28, "default diversity").met is False


def test_results_of_an_earlier_protocol_are_listed_as_not_rerun_and_not_reported(tmp_path):
    (tmp_path / "pipelines.json").write_text(json.dumps(_pipelines(0.9, 1.0, protocol="v2")))
    (tmp_path / "table1.json").write_text(json.dumps({"benchmark": "table1", "protocol": "v2", "rows": []}))
    page = report.render(tmp_path)
    assert "## The raw network" not in page and not any(t.issue == 28 and t.met for t in report.targets(tmp_path))
    stale = page.split("## Not rerun under v3")[1]
    assert "`pipelines.json` (v2)" not in stale  # a section's own file is left out, not listed twice
    assert "`table1.json` (v2)" in stale
    # and a self-improvement run of another protocol is "not measured", not met
    (tmp_path / "self_improvement.json").write_text(json.dumps({"protocol": "v2", "rounds": []}))
    assert _target(tmp_path, 28, "`data improve`").met is None


def test_bench_report_only_writes_the_page_from_the_json_and_runs_nothing(tmp_path, capsys):
    (tmp_path / "pipelines.json").write_text(json.dumps(_pipelines(0.2, 7.0)))
    page = tmp_path / "RESULTS.md"
    assert main(["bench", "--out", str(tmp_path), "--report", str(page), "--report-only"]) == 0
    assert page.read_text() == report.render(tmp_path)
    assert not (tmp_path / "summary.json").exists() and not (tmp_path / "runs.jsonl").exists()
    assert main(["bench", "--out", str(tmp_path), "--report-only"]) == 2
    assert "--report" in one_line_error(capsys)
    assert main(["bench", "--out", str(tmp_path / "none"), "--report", str(page), "--report-only"]) == 2
    assert "no such folder" in one_line_error(capsys)


def test_the_report_reads_json_only_and_loads_no_torch_or_mujoco():
    code = "import sys; from evograsp.benchmarks import report; report.render('bench/results'); "
    code += "print('torch' in sys.modules, 'mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
