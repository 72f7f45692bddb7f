"""``evograsp evolve``: rounds of sampling, labelling and HPO finetuning (:func:`evograsp.evolution.evolve_runs`)."""

from __future__ import annotations

from pathlib import Path

import typer

from evograsp.commands.options import config_options
from evograsp.evolution.config import EvolveConfig


def register(app: typer.Typer) -> None:
    app.command(
        "evolve", help="Evolve the consistency model with preference labels (HPO + LoRA), resumable per round."
    )(evolve)


#: the settings ``evolve`` exposes, one option each (``--top-k`` ↔ ``top_k``), written once in EvolveConfig
EVOLVE_FIELDS = (
    "mode",
    "rounds",
    "steps",
    "num",
    "beta",
    "n_ft",
    "lr",
    "lr_rule",
    "lr_max",
    "lr_down",
    "lr_up",
    "loss",
    "target",
    "reference",
    "kl",
    "anchor",
    "depth_tether",
    "pull",
    "pull_to",
    "top_k",
    "labels",
    "depth_weight",
    "project",
    "collapse_band",
    "replay",
    "guided",
    "explore",
    "table",
    "table_height",
    "eval_num",
    "seed",
)

# the command's own options (what to evolve, from which model, with which labels): not settings of the run
_OUT = typer.Option(..., "--out", help="run folder (rounds/, evolve.jsonl, evolution.png)")
_MESH = typer.Option(None, "--mesh", help="evolve on one object mesh")
_DATASET = typer.Option(None, "--dataset", help="evolve on a dataset: multidex, dexgraspnet or dga")
_ROOT = typer.Option(None, "--root", help="dataset folder (with --dataset)")
_SPLIT = typer.Option("test", "--split")
_OBJECTS = typer.Option(None, "--objects", min=1, help="use the first N objects of the dataset")
_SCALE = typer.Option(1.0, "--scale", help="mesh scale (with --mesh)")
_PREFERENCE = typer.Option("sim", "--preference", help="sim, human or region:…")
_STORE = typer.Option(None, "--store", help="labelling store (with --preference human)")
_HAND = typer.Option(
    "shadow", "--hand", help="the hand to evolve: shadow, leap or allegro (--model must be that hand's)"
)
_MODEL = typer.Option(None, "--model", help="consistency model folder (default: the --hand's shipped one)")
_NO_EVAL = typer.Option(False, "--no-eval", help="skip the held-out evaluation each round")


@config_options(
    EvolveConfig, EVOLVE_FIELDS, negated={"guided": "--no-guidance"}, options={"table_height": {"show_default": False}}
)
def evolve(
    out: Path = _OUT,
    mesh: Path | None = _MESH,
    dataset: str | None = _DATASET,
    root: Path | None = _ROOT,
    split: str = _SPLIT,
    objects: int | None = _OBJECTS,
    scale: float = _SCALE,
    preference: str = _PREFERENCE,
    store: Path | None = _STORE,
    hand: str = _HAND,
    model: Path | None = _MODEL,
    no_eval: bool = _NO_EVAL,
    cfg: EvolveConfig = None,  # built from the options of EVOLVE_FIELDS (see config_options)
) -> None:
    from evograsp.evolution import evolve_runs, plan_runs, sim_evaluator
    from evograsp.evolution.evolve import table_of
    from evograsp.evolution.hands import hand_model
    from evograsp.evolution.preferences import parse_preference
    from evograsp.paths import check_writable

    _check_objects(mesh, dataset, root, objects)
    # the hand's model (its shipped one unless given): an unknown hand, or a --model of another hand, is one
    # line before anything is written
    base = hand_model(model, hand)
    check_writable(out, "--out", folder=True)
    # the labels and the held-out judge are the model's hand's (the evolver binds them to it)
    source = parse_preference(preference, store, cfg.top_k, cfg.labels, cfg.depth_weight, table=table_of(cfg))
    evaluator = None if no_eval else sim_evaluator(table=table_of(cfg))
    plans = plan_runs(_objects(mesh, scale, dataset, root, split, objects), cfg.mode, out)
    results = evolve_runs(base, plans, cfg, lambda plan: source, lambda plan: evaluator)
    if preference == "human":  # one round per labelled, unused batch of the store, not fresh samples
        _report_human(results, store)
    else:
        _report(results)


def _check_objects(mesh: Path | None, dataset: str | None, root: Path | None, objects: int | None) -> None:
    """One line unless the options name the objects one way: a mesh, or a dataset with its folder."""
    from evograsp.errors import InputError

    if (mesh is None) == (dataset is None):
        raise InputError("give exactly one of --mesh FILE or --dataset NAME --root PATH")
    if dataset is not None and root is None:
        raise InputError("--dataset needs --root PATH")
    if mesh is not None and (root is not None or objects is not None):
        raise InputError("--root and --objects go with --dataset, not with --mesh")


def _report_human(results: list, store: Path | None) -> None:
    """Each run's rounds from the store's batches; none at all is one line."""
    from evograsp.errors import InputError

    if not any(res.records for res in results):
        raise InputError(
            f"{store} holds no labelled, unused batch of these objects sampled from this model: "
            "label one with `evograsp label` first"
        )
    for res in results:
        for rec in res.records:
            print(
                f"{res.plan.name}: round {rec['round']} from store batch {rec['store_batch']} "
                f"({rec['preferred']} preferred, {rec['not_preferred']} not)  ({res.plan.folder})"
            )


def _report(results: list) -> None:
    """Each run's last round and its held-out Suc.6 from round 0 to there."""
    for res in results:
        first, last = res.records[0], res.records[-1]
        held_out = (
            f"held-out Suc.6 {first['eval_suc6']:.3f} → {last['eval_suc6']:.3f}"
            if "eval_suc6" in first and "eval_suc6" in last
            else "no held-out evaluation"
        )
        print(f"{res.plan.name}: round {last['round']}  {held_out}  ({res.plan.folder})")


def _objects(
    mesh: Path | None, scale: float, dataset: str | None, root: Path | None, split: str, limit: int | None
) -> list:
    """The objects the options name: one mesh, or the first ``limit`` objects of a dataset split."""
    from evograsp.data import load_dataset
    from evograsp.objects import load_object

    if mesh is not None:
        return [load_object(mesh, scale)]
    refs = load_dataset(dataset, root, split=split).objects
    return [load_object(r.mesh, r.scale, name=r.name) for r in refs[:limit]]
