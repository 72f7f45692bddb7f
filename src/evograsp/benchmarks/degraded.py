"""The degraded model (paper Fig. 6): the evolution curve of a model distilled from a teacher trained on
noisy poses, against the original model's line and its own curve."""

from __future__ import annotations

from pathlib import Path

from evograsp.benchmarks.common import Table, save_result
from evograsp.benchmarks.plots import plot_curves


def compare_degraded(degraded: dict, original: dict, out: Path) -> dict:
    """Fig. 6: the degraded model's curve against the original model's line (its round-0 Suc.6, not
    evolved) and against the original's own evolution curve; adds the verdicts to degraded.json (with
    several seeds, each seed's too: ``ends_above_original_start_per_seed``)."""
    deg, orig = degraded["suc6"], original["suc6"]
    per_seed = degraded.get("per_seed", {})
    degraded = {
        **degraded,
        "original_suc6": orig,
        "original_start": orig[0],
        "ends_above_original_start": deg[-1] > orig[0],
        "ends_above_original_evolved": deg[-1] > orig[-1],
        "ends_above_original_start_per_seed": [bool(v["suc6"][-1] > orig[0]) for v in per_seed.values()],
    }
    rows = [[r, deg[r], degraded["pen_mm"][r], orig[0], orig[r] if r < len(orig) else None] for r in range(len(deg))]
    save_result(
        out,
        "degraded",
        degraded,
        [
            Table(
                "Degraded model: held-out Suc.6 per round vs the original model",
                [
                    "round",
                    "Suc.6 degraded",
                    "Pen. (mm) degraded",
                    "Suc.6 original (start)",
                    "Suc.6 original (evolving)",
                ],
                rows,
            )
        ],
    )
    plot_curves(
        {
            "degraded model (evolving)": deg,
            "original model (not evolved)": [orig[0]] * len(deg),
            "original model (evolving)": orig,
        },
        "held-out Suc.6",
        Path(out) / "degraded_vs_original.png",
    )
    return degraded
