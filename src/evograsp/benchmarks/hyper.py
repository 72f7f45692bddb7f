"""The hyperparameter table in small: the evolution's gain for each (K, β, N_ft) of a grid, everything
else one base configuration's."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from evograsp.benchmarks.common import Table, machine, models_hand, protocol_version, save_result
from evograsp.benchmarks.evolution import evolve_objects, mean_curve, sim_source
from evograsp.benchmarks.plots import plot_hyper
from evograsp.evolution import EvolveConfig, sim_evaluator
from evograsp.objects import GraspObject

#: (K, β, N_ft): the paper's grid in small
HYPER_GRID = tuple((k, b, n) for k in (2, 4) for b in (0.1, 1.0, 2.0) for n in (1, 5))


def hyperparameter_table(
    cm: str,
    objects: list[GraspObject],
    out: Path,
    base: EvolveConfig,
    grid=HYPER_GRID,
    workers: int | None = None,
    protocol=None,
) -> dict:
    """Each (K, β, N_ft) of ``grid`` replacing those of ``base``; everything else, the preference source's
    label rule, top k and depth weight and the mode included, is ``base``'s."""
    hand = models_hand(cm)
    results = []
    for k, beta, n_ft in grid:
        cfg = replace(base, beta=beta, n_ft=n_ft, steps=k)
        tag = f"K{k}_beta{beta:g}_nft{n_ft}"
        logs = evolve_objects(
            cm,
            objects,
            cfg,
            Path(out) / "hyper" / tag,
            lambda o, c=cfg: sim_source(c, protocol, workers),
            lambda o: sim_evaluator(protocol, workers=workers),
            desc=tag,
        )
        suc, pen = mean_curve(logs, "eval_suc6"), mean_curve(logs, "eval_pen_mm")
        results.append(
            {
                "K": k,
                "beta": beta,
                "n_ft": n_ft,
                "suc6_start": suc[0],
                "suc6_end": suc[-1],
                "suc6_gain": suc[-1] - suc[0],
                "pen_start": pen[0],
                "pen_end": pen[-1],
            }
        )
    # config: what the rows share (kl, pull, …); each row replaces K, β and N_ft
    data = {
        "benchmark": "hyperparameters",
        "protocol": protocol_version(protocol),
        "hand": hand,
        "rounds": base.rounds,
        "mode": base.mode,  # also inside the config: kept beside it for the readers of older files
        "objects": [o.name for o in objects],
        "rows": results,
        "config": base.to_dict(),
        "machine": machine(),
    }
    rows = [
        [r["K"], r["beta"], r["n_ft"], r["suc6_start"], r["suc6_end"], r["suc6_gain"], r["pen_end"]] for r in results
    ]
    save_result(
        out,
        "hyperparameters",
        data,
        [
            Table(
                f"Hyperparameters ({base.rounds} rounds, {len(objects)} objects)",
                ["K", "β", "N_ft", "Suc.6 start", "Suc.6 end", "gain", "Pen. end (mm)"],
                rows,
            )
        ],
    )
    plot_hyper(data, Path(out) / "hyperparameters.png")
    return data
