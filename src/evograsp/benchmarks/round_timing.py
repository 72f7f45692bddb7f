"""One evolution round's time, split between sampling, simulation (labelling) and finetuning."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from evograsp.benchmarks.common import Table, machine, protocol_version, save_result
from evograsp.benchmarks.evolution import sim_source
from evograsp.evolution import EvolveConfig, Evolver
from evograsp.objects import GraspObject


def round_timing(cm: str, obj: GraspObject, out: Path, repeats: int = 3, protocol=None) -> dict:
    """One round: 32 grasps, K = 4, sim labels, N_ft = 1 — split between sampling, simulation, finetuning."""
    cfg = EvolveConfig(rounds=repeats, num=32, steps=4, n_ft=1)
    run = Path(out) / "round_timing"
    if run.exists():
        shutil.rmtree(run)
    ev = Evolver(cm, [obj], sim_source(cfg, protocol), cfg, run, evaluator=None)
    recs = [ev.run_round(r) for r in range(1, repeats + 1)]
    keys = ("time_sampling_s", "time_labelling_s", "time_finetuning_s")
    split = {k: float(np.median([r[k] for r in recs])) for k in keys}
    split["time_round_s"] = sum(split.values())
    data = {
        "benchmark": "round_timing",
        "protocol": protocol_version(protocol),
        "hand": ev.hand,
        "object": obj.name,
        "repeats": repeats,
        **split,
        "machine": machine(),
    }
    save_result(
        out,
        "round_timing",
        data,
        [
            Table(
                "One evolution round (32 grasps, K = 4, sim labels, N_ft = 1), median",
                ["sampling (s)", "simulation (s)", "finetuning (s)", "round (s)"],
                [[split[k] for k in (*keys, "time_round_s")]],
            )
        ],
    )
    return data
