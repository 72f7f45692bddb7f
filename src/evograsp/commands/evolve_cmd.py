"""``evograsp evolve``: rounds of sampling, labelling and HPO finetuning."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from evograsp.hpo.config import MODES, EvolveConfig

#: the option defaults are the settings' own (torch-free: ``evograsp --help`` stays fast)
_D = EvolveConfig()


def register(app: typer.Typer) -> None:
    app.command("evolve", help="Evolve the consistency model with preference labels (HPO + LoRA), resumable per round.")(evolve)


def make_source(spec: str, store: Optional[Path], top_k: int):
    from evograsp.errors import InputError
    from evograsp.hpo import Region, RegionPreference, SimPreference

    if spec == "sim":
        return SimPreference(top_k=top_k)
    if spec.startswith("region:"):
        return RegionPreference(Region.parse(spec[len("region:") :]), SimPreference(top_k=top_k))
    if spec == "human":
        if store is None:
            raise InputError("--preference human reads labels from a labelling store: pass --store DB")
        from evograsp.store.preference import StoredPreference

        return StoredPreference(store)
    raise InputError(f"unknown preference '{spec}' (sim, human or region:sphere:x,y,z,r / region:box:x0,y0,z0,x1,y1,z1)")


def evolve(
    out: Path = typer.Option(..., "--out", help="run folder (rounds/, evolve.jsonl, evolution.png)"),
    mesh: Optional[Path] = typer.Option(None, "--mesh", help="evolve on one object mesh"),
    dataset: Optional[str] = typer.Option(None, "--dataset", help="evolve on a dataset: multidex, dexgraspnet or dga"),
    root: Optional[Path] = typer.Option(None, "--root", help="dataset folder (with --dataset)"),
    split: str = typer.Option("test", "--split"),
    objects: Optional[int] = typer.Option(None, "--objects", help="use the first N objects of the dataset"),
    mode: str = typer.Option(MODES[0], "--mode", help="per-object (one adapter each) or dataset (one adapter)"),
    scale: float = typer.Option(1.0, "--scale", help="mesh scale (with --mesh)"),
    rounds: int = typer.Option(_D.rounds, "--rounds"),
    steps: int = typer.Option(_D.steps, "--steps", help="K sampling steps (≥ 2)"),
    num: int = typer.Option(_D.num, "--num", help="grasps sampled per object per round"),
    preference: str = typer.Option("sim", "--preference", help="sim, human or region:…"),
    store: Optional[Path] = typer.Option(None, "--store", help="labelling store (with --preference human)"),
    model: Optional[Path] = typer.Option(None, "--model", help="consistency model folder (default: shipped)"),
    beta: float = typer.Option(_D.beta, "--beta"),
    n_ft: int = typer.Option(_D.n_ft, "--n-ft", help="finetuning passes per round"),
    lr: float = typer.Option(_D.lr, "--lr"),
    loss: str = typer.Option(_D.loss, "--loss", help="hpo or dpo (paired Diffusion-DPO)"),
    target: str = typer.Option(_D.target, "--target", help="what each step's Gaussian scores: next (the step's next sample, "
                               "the paper's HPO) or endpoint (the trajectory's final grasp)"),
    reference: str = typer.Option(_D.reference, "--reference", help="what the log-ratios are taken against: base (the network "
                                  "with the adapter disabled, the paper's) or previous (the policy at the start of each round)"),
    kl: float = typer.Option(_D.kl, "--kl", help="weight of the KL penalty that keeps the policy near the reference (0: off)"),
    pull: float = typer.Option(_D.pull, "--pull", help="weight of the pull of each step's consistency estimate towards "
                               "a preferred grasp (its own, or the nearest one for a non-preferred trajectory; 0: off, the paper's loss alone)"),
    top_k: int = typer.Option(5, "--top-k", help="sim rule: at most this many preferred per batch"),
    replay: int = typer.Option(_D.replay, "--replay", help="also finetune on the labelled batches of this many earlier rounds (0: this round's only)"),
    no_guidance: bool = typer.Option(False, "--no-guidance"),
    explore: Optional[float] = typer.Option(None, "--explore", help="guidance strength λ (0–1) of the training rounds' sampling; "
                                            "λ < 1 keeps part of each step's noise as exploration (default: as the held-out sampling)"),
    no_eval: bool = typer.Option(False, "--no-eval", help="skip the held-out evaluation each round"),
    eval_num: int = typer.Option(_D.eval_num, "--eval-num", help="held-out grasps per object each round (the same seeds every round)"),
    seed: int = typer.Option(_D.seed, "--seed"),
) -> None:
    from evograsp.data import load_dataset
    from evograsp.errors import InputError
    from evograsp.hpo import Evolver, sim_evaluator
    from evograsp.models.shipped import shipped_model_path
    from evograsp.objects import load_object

    if (mesh is None) == (dataset is None):
        raise InputError("give exactly one of --mesh FILE or --dataset NAME --root PATH")
    if mode not in MODES:
        raise InputError(f"--mode must be {' or '.join(MODES)}")
    cfg = EvolveConfig(rounds=rounds, steps=steps, num=num, beta=beta, n_ft=n_ft, lr=lr, loss=loss,
                       kl=kl, pull=pull, replay=replay, eval_num=eval_num, guided=not no_guidance, explore=explore, target=target,
                       reference=reference, seed=seed)  # fmt: skip
    if mesh is not None:
        objs = [load_object(mesh, scale)]
    else:
        if root is None:
            raise InputError("--dataset needs --root PATH")
        refs = load_dataset(dataset, root, split=split).objects
        objs = [load_object(r.mesh, r.scale, name=r.name) for r in refs[:objects]]
    base = model or shipped_model_path()
    source = make_source(preference, store, top_k)
    evaluator = None if no_eval else sim_evaluator()
    groups = [[o] for o in objs] if mode == "per-object" and len(objs) > 1 else [objs]
    if preference == "human":  # one round per labelled, unused batch of the store, not fresh samples
        from evograsp.hpo.evolve import plot_evolution

        learnt = 0
        for g in groups:
            run_dir = out / g[0].name if len(groups) > 1 else out
            recs = source.evolve(Evolver(base, g, source, cfg, run_dir, evaluator), limit=rounds)
            for rec in recs:
                print(f"{', '.join(o.name for o in g)}: round {rec['round']} from store batch {rec['store_batch']} "
                      f"({rec['preferred']} preferred, {rec['not_preferred']} not)  ({run_dir})")  # fmt: skip
            if recs:
                plot_evolution(run_dir / "evolve.jsonl", run_dir / "evolution.png")
            learnt += len(recs)
        if not learnt:
            raise InputError(f"{store} holds no labelled, unused batch of these objects sampled from this model: "
                             "label one with `evograsp label` first")  # fmt: skip
        return
    for g in groups:
        run_dir = out / g[0].name if len(groups) > 1 else out
        recs = Evolver(base, g, source, cfg, run_dir, evaluator).run()
        last = recs[-1]
        held_out = (f"held-out Suc.6 {recs[0]['eval_suc6']:.3f} → {last['eval_suc6']:.3f}"
                    if "eval_suc6" in recs[0] and "eval_suc6" in last else "no held-out evaluation")  # fmt: skip
        print(f"{', '.join(o.name for o in g)}: round {last['round']}  {held_out}  ({run_dir})")
