"""``evolution.png``: held-out and training-sample success and penetration per round of a run's log."""

from __future__ import annotations

from pathlib import Path

from evograsp.evolution.run_folder import read_log
from evograsp.plotting import pyplot, save_figure


def plot_run_log(log: Path, out: Path) -> Path | None:
    """Draw ``out`` from the run log ``log`` (nothing when the log is empty)."""
    recs = read_log(log)
    if not recs:
        return None
    fig, ax = pyplot().subplots(1, 2, figsize=(10, 3.6))
    for key, lab in (("eval_suc6", "held-out Suc.6"), ("suc6", "training sample Suc.6")):
        pts = [(r["round"], r[key]) for r in recs if r.get(key) is not None]
        if pts:
            ax[0].plot(*zip(*pts), marker="o", label=lab)
    for key, lab in (("eval_pen_mm", "held-out Pen. (mm)"), ("pen_mm", "training sample Pen. (mm)")):
        pts = [(r["round"], r[key]) for r in recs if r.get(key) is not None]
        if pts:
            ax[1].plot(*zip(*pts), marker="o", label=lab)
    for a, t in zip(ax, ("success", "penetration")):
        a.set_xlabel("round")
        a.set_title(t)
        a.grid(alpha=0.3)
        if a.lines:
            a.legend()
    return save_figure(fig, out)
