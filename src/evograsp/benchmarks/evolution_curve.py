"""The evolution curve (paper Fig. 3): held-out Suc.6 and Pen. per round of evolving from one model, and a
finished curve read back when a later benchmark needs it (the degraded model's comparison)."""

from __future__ import annotations

from pathlib import Path

from evograsp.benchmarks.common import Table, machine, models_hand, protocol_version, save_result
from evograsp.benchmarks.evolution import evolve_objects, seed_runs, seed_summary, sim_source
from evograsp.benchmarks.plots import plot_evolution, plot_seed_curve
from evograsp.evolution import EvolveConfig, sim_evaluator
from evograsp.objects import GraspObject
from evograsp.resumable import read_back


def evolution_curve(
    cm: str,
    objects: list[GraspObject],
    out: Path,
    cfg: EvolveConfig | None = None,
    name: str = "evolution",
    workers: int | None = None,
    protocol=None,
    seeds: list[int] | None = None,
    object_set: str | None = None,
) -> dict:
    """The evolution curve: held-out Suc.6 and Pen. per round, mean over objects; with several
    ``seeds`` the mean over seeds (``suc6``, ``pen_mm``), their standard errors (``suc6_se``) and each
    seed's gain (``suc6_gain_per_seed``; ``suc6_gain`` is their mean, ``suc6_gain_se`` its error)."""
    cfg = cfg or EvolveConfig()
    hand = models_hand(cm)

    def one(c: EvolveConfig, folder: Path) -> dict[str, list[dict]]:
        return evolve_objects(
            cm,
            objects,
            c,
            folder,
            lambda o: sim_source(c, protocol, workers),
            lambda o: sim_evaluator(protocol, workers=workers),
            desc=f"{name} seed {c.seed}",
        )

    runs = seed_runs(seeds, cfg, Path(out) / name, one)
    summ = seed_summary(runs, {"suc6": "eval_suc6", "pen_mm": "eval_pen_mm", "train_suc6": "suc6"})
    suc, pen = summ["suc6"], summ["pen_mm"]
    collapses = {str(s): [r["round"] for o in logs.values() for r in o if r.get("collapse")] for s, logs in runs}
    data = {
        "benchmark": name,
        "protocol": protocol_version(protocol),
        "model": cm,
        "hand": hand,
        "config": cfg.to_dict(),
        "mode": cfg.mode,  # also inside the config: kept beside it for the readers of older files
        **({"object_set": object_set} if object_set else {}),
        "objects": [o.name for o in objects],
        "suc6": suc,
        "pen_mm": pen,
        "suc6_gain": suc[-1] - suc[0],
        "pen_change_mm": pen[-1] - pen[0],
        "suc6_se": summ["suc6_se"],
        "pen_mm_se": summ["pen_mm_se"],
        "suc6_gain_se": summ["suc6_change_se"],
        "suc6_gain_per_seed": summ["suc6_change_per_seed"],
        "pen_change_per_seed": summ["pen_mm_change_per_seed"],
        "train_suc6": summ["train_suc6"],
        "seeds": summ["seeds"],
        "collapses": collapses,
        "per_object": runs[0][1],
        "per_seed": summ["per_seed"],
        "machine": machine(),
    }
    write_curve(out, name, data)
    return data


def write_curve(out: Path, name: str, data: dict) -> None:
    """``<name>.json``, ``<name>.md`` and the two plots of an evolution result ``data``."""
    suc, pen = data["suc6"], data["pen_mm"]
    rows = [[r, suc[r], data["suc6_se"][r], pen[r], data["pen_mm_se"][r]] for r in range(len(suc))]
    gains = ", ".join(f"seed {s}: {g:+.3f}" for s, g in zip(data["seeds"], data["suc6_gain_per_seed"]))
    save_result(
        out,
        name,
        data,
        [
            Table(
                f"{name}: held-out Suc.6 and Pen. per round (mean over {len(data['objects'])} objects and "
                f"{len(data['seeds'])} seed(s), ± standard error over seeds)",
                ["round", "Suc.6", "± SE", "Pen. (mm)", "± SE"],
                rows,
            ),
            Table(
                f"{name}: gain after {len(suc) - 1} rounds",
                ["Suc.6 gain (mean)", "± SE", "per seed", "Pen. change (mm)"],
                [[data["suc6_gain"], data["suc6_gain_se"], gains, data["pen_change_mm"]]],
            ),
        ],
    )
    plot_evolution(data, Path(out) / f"{name}.png")
    plot_seed_curve(data, Path(out) / f"{name}_seeds.png")


def stored_curve(
    out: Path,
    name: str,
    cfg: EvolveConfig,
    objects: list[GraspObject],
    protocol=None,
    seeds: list[int] | None = None,
    hand: str | None = None,
) -> dict | None:
    """A finished curve benchmark in ``out`` run with this configuration on these objects (and, given
    ``hand``, with a model of that hand), else None."""
    import json

    from evograsp.hand import DEFAULT_HAND, get_hand

    path = Path(out) / f"{name}.json"
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    same = (
        data.get("config") == read_back(cfg.to_dict())  # the configuration as the stored one reads back
        and (seeds is None or data.get("seeds", [cfg.seed]) == list(seeds))
        and data.get("objects") == [o.name for o in objects]
        # a file written before the mode lived in the config says it only beside it
        and data.get("mode", "per-object") == cfg.mode
        and data.get("protocol", "v1") == protocol_version(protocol)
        # a file written before hands were recorded is the default hand's
        and (hand is None or data.get("hand", DEFAULT_HAND) == get_hand(hand).name)
    )
    return data if same else None
