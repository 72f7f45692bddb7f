"""Plots of the benchmark results, drawn from their JSON (so a finished run can be re-plotted:
``python -m evograsp.benchmarks.plots bench/results``)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from evograsp.plotting import pyplot as _plt
from evograsp.plotting import save_figure


def plot_methods(data: dict, path: Path) -> Path:
    """Table 1 / Table 2: Suc.6 against time per object (log), Pen. as the marker's colour."""
    plt = _plt()
    rows = data["rows"]
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    x = [r["time_per_object_s"] for r in rows]
    sc = ax.scatter(x, [r["suc6"] for r in rows], c=[r["pen_mm"] for r in rows], cmap="viridis_r", s=60, zorder=3)
    for r, xi in zip(rows, x):
        ax.annotate(r["name"], (xi, r["suc6"]), textcoords="offset points", xytext=(5, 4), fontsize=7)
    ax.set_xscale("log")
    lo, hi = min(x), max(x)
    ax.set_xlim(lo / 1.5, hi * 6)  # room for the labels right of the points
    ax.set_xlabel("time per object, 32 grasps (s, log scale)")
    ax.set_ylabel("Suc.6")
    ax.grid(alpha=0.3)
    fig.colorbar(sc, ax=ax, label="Pen. (mm)")
    return save_figure(fig, path)


def plot_evolution(data: dict, path: Path) -> Path:
    """Held-out Suc.6 and Pen. per round: the mean over objects, each object thin."""
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.4))
    for key, a, title in (("eval_suc6", ax[0], "held-out Suc.6"), ("eval_pen_mm", ax[1], "held-out Pen. (mm)")):
        for log in data["per_object"].values():
            a.plot([r["round"] for r in log], [r.get(key) for r in log], color="0.75", lw=0.8)
        mean = data["suc6"] if key == "eval_suc6" else data["pen_mm"]
        a.plot(range(len(mean)), mean, "o-", color="tab:blue" if key == "eval_suc6" else "tab:red", lw=2, label="mean")
        a.set_title(title)
        a.set_xlabel("round")
        a.set_xticks(range(len(mean)))
        a.grid(alpha=0.3)
    ax[0].legend()
    fig.suptitle(f"{data['benchmark']}: {len(data['per_object'])} objects (grey: each object)", fontsize=10)
    return save_figure(fig, path)


def plot_hyper(data: dict, path: Path) -> Path:
    """The hyperparameter table: Suc.6 gain after the last round per (K, β, N_ft)."""
    plt = _plt()
    rows = data["rows"]
    labels = [f"K{r['K']} β{r['beta']:g} N{r['n_ft']}" for r in rows]
    gains = [r["suc6_gain"] for r in rows]
    fig, ax = plt.subplots(figsize=(8, 3.4))
    ax.bar(labels, gains, color=["tab:green" if g > 0 else "tab:red" for g in gains])
    ax.axhline(0, color="k", lw=0.8)
    ax.set_ylabel(f"Suc.6 gain after {data['rounds']} rounds")
    ax.tick_params(axis="x", rotation=45, labelsize=8)
    ax.grid(axis="y", alpha=0.3)
    return save_figure(fig, path)


def plot_seed_curve(data: dict, path: Path) -> Path:
    """Held-out Suc.6 per round: the mean over seeds with its standard error as error bars, each seed thin."""
    fig, ax = _plt().subplots(figsize=(5.5, 3.6))
    for v in data.get("per_seed", {}).values():
        ax.plot(range(len(v["suc6"])), v["suc6"], color="0.75", lw=0.8)
    suc = data["suc6"]
    ax.errorbar(range(len(suc)), suc, yerr=data.get("suc6_se"), fmt="o-", capsize=3, lw=2, label="mean ± SE")
    ax.set_xlabel("round")
    ax.set_ylabel("held-out Suc.6")
    gains = ", ".join(f"{g:+.3f}" for g in data.get("suc6_gain_per_seed", []))
    ax.set_title(f"{data['benchmark']}: {len(data.get('seeds', [0]))} seed(s), gains {gains}", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend()
    return save_figure(fig, path)


def plot_curves(curves: dict[str, list[float]], ylabel: str, path: Path) -> Path:
    """Curves per round on one axis; a flat one (a line to compare against) dashed."""
    fig, ax = _plt().subplots(figsize=(5.5, 3.6))
    for label, ys in curves.items():
        flat = len(set(ys)) == 1 and len(ys) > 1
        ax.plot(range(len(ys)), ys, "--" if flat else "o-", label=label)
    ax.set_xlabel("round")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend()
    return save_figure(fig, path)


#: region.png is drawn by the benchmark itself (two curves on one axis)
PLOTTERS = {
    "table1": plot_methods,
    "table2": plot_methods,
    "evolution": plot_evolution,
    "degraded": plot_evolution,
    "hyperparameters": plot_hyper,
}


def plot_all(folder: Path) -> list[Path]:
    """Draw ``<name>.png`` for every result JSON in ``folder`` that has a plotter."""
    done = []
    for name, fn in PLOTTERS.items():
        src = Path(folder) / f"{name}.json"
        if src.exists():
            done.append(fn(json.loads(src.read_text()), Path(folder) / f"{name}.png"))
    return done


if __name__ == "__main__":
    for p in plot_all(Path(sys.argv[1] if len(sys.argv) > 1 else "bench/results")):
        print(p)
