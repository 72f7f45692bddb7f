"""The demo's report: ``index.html`` with the results table, the evolution curve, the speed
comparison and 3D views (one self-contained view file per object, best and worst grasps)."""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from evograsp.paths import atomic_write_text
from evograsp.plotting import figure_data_uri, pyplot

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,sans-serif;margin:2rem auto;max-width:1100px;color:#222;
padding:0 1rem}
h1{margin-bottom:.2rem} .sub{color:#666;margin-top:0}
table{border-collapse:collapse;margin:1rem 0} th,td{border:1px solid #ccc;padding:.35rem .7rem;text-align:right}
th{background:#f3f3f3} td:first-child,th:first-child{text-align:left}
.views{display:grid;grid-template-columns:1fr;gap:1rem}
.views figure{margin:0;border:1px solid #ddd;border-radius:6px;overflow:hidden}
.views iframe{width:100%;height:560px;border:0} figcaption{padding:.4rem .6rem;background:#fafafa;font-size:.9rem}
img.plot{max-width:100%;border:1px solid #eee}
"""


def _evolution_plot(rounds: list[dict], n: int) -> str:

    fig, ax = pyplot().subplots(1, 2, figsize=(9, 3.3))
    r = [x["round"] for x in rounds if x.get("eval_suc6") is not None]
    p = np.array([x["eval_suc6"] for x in rounds if x.get("eval_suc6") is not None])
    # the binomial standard error of a success rate over n held-out grasps: what noise alone moves
    ax[0].errorbar(r, p, yerr=np.sqrt(p * (1 - p) / n), fmt="o-", capsize=3)
    ax[0].set_title(f"held-out Suc.6 (± 1 s.e., {n} grasps)")
    ax[1].plot(r, [x["eval_pen_mm"] for x in rounds if x.get("eval_pen_mm") is not None], "o-", color="tab:red")
    ax[1].set_title("held-out Pen. (mm)")
    for a in ax:
        a.set_xlabel("round")
        a.set_xticks(r)
        a.grid(alpha=0.3)
    return figure_data_uri(fig)


def _speed_plot(speed: list[dict]) -> str:
    fig, ax = pyplot().subplots(figsize=(7, 1.0 + 0.45 * len(speed)))
    ax.barh([s["method"] for s in speed][::-1], [s["time_s"] for s in speed][::-1], color="tab:blue")
    ax.set_xscale("log")
    ax.set_xlabel("seconds for the grasp batch (log scale)")
    return figure_data_uri(fig)


def _table(columns: list[str], rows: list[list]) -> str:
    def cell(v):
        return f"{v:.3f}" if isinstance(v, float) else html.escape(str(v))

    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f"<td>{cell(v)}</td>" for v in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def best_and_worst(ev, k: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the k best (successful, least penetrating) and k worst grasps."""
    score = np.where(ev.suc6, 0.0, 1000.0) + np.asarray(ev.pen_mm) - 10.0 * np.asarray(ev.suc1)
    order = np.argsort(score, kind="stable")
    return order[:k], order[::-1][:k]


def write_report(out: Path, summary: dict, views: list) -> Path:
    """Write ``out/index.html`` and ``out/views/<object>.html``; returns the index path. The views draw
    ``summary["hand"]``'s grasps (the default hand's in a summary that names none)."""
    from evograsp.hand import DEFAULT_HAND
    from evograsp.view import grasp_scene, write_html

    hand = summary.get("hand", DEFAULT_HAND)

    out = Path(out)
    (out / "views").mkdir(parents=True, exist_ok=True)
    figures = []
    for obj, poses, ev in views:
        best, worst = best_and_worst(ev)
        idx = list(best) + list(worst)
        titles = [f"best {i + 1}" for i in range(len(best))] + [f"worst {i + 1}" for i in range(len(worst))]
        scene = grasp_scene(obj, poses[idx], suc6=ev.suc6[idx], pen_mm=ev.pen_mm[idx], titles=titles, hand=hand)
        write_html(scene, out / "views" / f"{obj.name}.html", title=f"{obj.name}: best and worst grasps")
        figures.append(
            f'<figure><iframe src="views/{html.escape(obj.name)}.html" title="{html.escape(obj.name)}"></iframe>'
            f"<figcaption>{html.escape(obj.name)} — best and worst grasps of the default pipeline (drag to orbit)"
            "</figcaption></figure>"
        )
    res = summary["results"]
    table = _table(
        ["object", "pipeline", "Suc.6", "Suc.1", "Pen. (mm)", "time (s)"],
        [[r["object"], r["pipeline"], r["suc6"], r["suc1"], r["pen_mm"], r["time_s"]] for r in res],
    )
    speed = summary["speed"]
    ref = speed[0]["time_s"]
    speed_table = _table(
        ["pipeline", f"time for {summary['config']['grasps']} grasps (s)", "speed-up"],
        [[s["method"], s["time_s"], f"{ref / s['time_s']:.1f}×"] for s in speed],
    )
    timed_on = ", ".join(speed[0].get("objects", [])) if speed else ""
    evo = summary["evolution"]
    evo_rows = [
        [r["round"], r.get("eval_suc6"), r.get("eval_pen_mm"), f"{r['lr']:.2g}" if r.get("lr") is not None else "–"]
        for r in evo["rounds"]
    ]
    evo_table = _table(["round", "held-out Suc.6", "held-out Pen. (mm)", "lr"], evo_rows)
    page = f"""<!doctype html><html lang="en"><head><meta charset="utf-8"><title>evograsp demo</title>
<style>{CSS}</style></head><body>
<h1>evograsp demo</h1>
<p class="sub">Grasps of the {html.escape(hand)} hand generated by the shipped consistency model for objects
made in code, judged by the MuJoCo shake test (protocol {html.escape(summary.get("protocol", "v2"))}), then evolved
by preference alignment. Total time {summary["seconds"]:.0f} s.</p>
<h2>Results</h2>
<p>{summary["config"]["grasps"]} grasps per object and pipeline, the same seed for each.
<b>guided</b>: physics-guided steps; <b>real-time</b>: no guidance; <b>project N</b>: N steps of the projection
out of the object; <b>best of k</b>: k times as many grasps drawn, the best ranked kept (by the hand's critic,
else the fingers' contact); <b>(raw)</b>: the network's output as sampled. <code>evograsp grasp</code>
(and <code>GraspSampler(model)</code>) gives
{html.escape(str(summary.get("default", "")))}. The teacher runs on {html.escape(timed_on)} only.</p>{table}
<h2>Speed</h2><p>The pipelines of the table above, each timed by the very call whose grasps it judged
(post-processing included), on {html.escape(timed_on)}.</p>{speed_table}
<img class="plot" alt="speed comparison" src="{_speed_plot(speed)}">
<h2>Evolution on {html.escape(evo["object"])}</h2>
<p>Sim-labelled HPO rounds (LoRA); each round judged on a held-out sample of {summary["config"]["grasps"]} grasps
with new seeds. With so few grasps a success rate moves by about ±{100 * 0.5 / summary["config"]["grasps"] ** 0.5:.0f}
points from sampling noise alone (error bars); <code>evograsp bench --only evolution</code> measures the curve over six
objects (docs/RESULTS.md).</p>
{evo_table}<img class="plot" alt="evolution curve" src="{_evolution_plot(evo["rounds"], summary["config"]["grasps"])}">
<h2>3D views</h2><div class="views">{"".join(figures)}</div>
</body></html>"""
    index = out / "index.html"
    atomic_write_text(index, page)
    return index
