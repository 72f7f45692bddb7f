"""The main job: a reduced ``evograsp demo`` writes a report whose tables, plots and 3D views exist
(and, where Chromium is installed, render in a real headless browser)."""

from __future__ import annotations

import html
import json
import re
from pathlib import Path

import pytest

from evograsp.cli import main


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demo") / "demo_out"
    assert main(["demo", "--quick", "--out", str(out), "--workers", "2"]) == 0
    return out


@pytest.mark.slow
def test_quick_demo_writes_tables_plots_and_views(report):
    page = (report / "index.html").read_text()
    tables = re.findall(r"<table>.*?</table>", page, flags=re.S)
    assert len(tables) == 3  # results, speed, evolution
    summary = json.loads((report / "summary.json").read_text())
    objects = sorted({r["object"] for r in summary["results"]})
    assert objects == ["bottle", "box"]
    # one row per object and pipeline (the teacher's on the first object only), with real numbers in range
    from evograsp.demo.run import DemoConfig
    from evograsp.sampling import SAMPLING

    names = [name for name, _, _ in DemoConfig.quick().pipelines()]
    default = SAMPLING.label("CM")
    assert summary["default"] == default and default in names and "CM-4 guided (raw)" in names
    assert names[:2] == ["teacher DDPM-10 guided (raw)", "teacher DDPM-10 guided + project 20, best of 3"]
    by_object = {o: [r["pipeline"] for r in summary["results"] if r["object"] == o] for o in objects}
    assert by_object == {"box": names, "bottle": [n for n in names if not n.startswith("teacher")]}
    for r in summary["results"]:
        assert 0.0 <= r["suc6"] <= r["suc1"] <= 1.0 and r["pen_mm"] >= 0.0 and r["time_s"] > 0.0
    for r in summary["results"]:
        assert f"<td>{r['object']}</td><td>{html.escape(r['pipeline'])}</td>" in tables[0]
    # the speed table times exactly the quality table's pipelines, with the times of the calls it judged
    speed = {s["method"]: s["time_s"] for s in summary["speed"]}
    assert list(speed) == names
    for s in summary["speed"]:
        assert s["objects"] == ["box"]
        assert s["time_s"] == next(r["time_s"] for r in summary["results"] if r["pipeline"] == s["method"])
        assert f"<td>{html.escape(s['method'])}</td>" in tables[1]
    # every pipeline timed (which is faster is the benchmark's to say, not a test's on shared cores)
    assert all(t > 0 for t in speed.values())
    # the evolution table has a row per round plus the round-0 baseline
    rounds = summary["evolution"]["rounds"]
    assert [r["round"] for r in rounds] == [0, 1] and tables[2].count("<tr>") == 1 + len(rounds)
    # two embedded plots (speed, evolution), PNG-decodable
    images = re.findall(r'<img class="plot" alt="([^"]+)" src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)
    assert [a for a, _ in images] == ["speed comparison", "evolution curve"]
    import base64

    assert all(base64.b64decode(b)[:8] == b"\x89PNG\r\n\x1a\n" and len(b) > 2000 for _, b in images)
    # a 3D view per object, linked from the index
    for name in objects:
        assert f'src="views/{name}.html"' in page
        view = (report / "views" / f"{name}.html").read_text()
        assert "best 1" in view and "worst 1" in view


@pytest.mark.slow
def test_demo_report_renders_in_a_browser(report, browser, tmp_path):
    page = browser.new_page(viewport={"width": 1100, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto((report / "index.html").as_uri())
    # the plots decoded to real images
    widths = page.eval_on_selector_all("img.plot", "els => els.map(e => e.naturalWidth)")
    assert len(widths) == 2 and min(widths) > 100
    # each embedded 3D view started drawing (scrolled into view: Chromium does not animate hidden frames)
    frames = page.locator("iframe")
    assert frames.count() == 2
    for k in range(frames.count()):
        frames.nth(k).scroll_into_view_if_needed()
        frame = frames.nth(k).element_handle().content_frame()
        frame.wait_for_function("window.evograsp && window.evograsp.viewer.frames > 0", timeout=60_000)
    page.screenshot(path=str(tmp_path / "demo.png"), full_page=True)
    page.close()
    assert errors == []
