"""``evograsp evolve``: rounds of sampling, labelling and HPO finetuning (:func:`evograsp.hpo.evolve_runs`)."""

from __future__ import annotations

from pathlib import Path

import typer

from evograsp.hpo.config import EvolveConfig

#: the option defaults are the settings' own (torch-free: ``evograsp --help`` stays fast)
_D = EvolveConfig()


def register(app: typer.Typer) -> None:
    app.command(
        "evolve", help="Evolve the consistency model with preference labels (HPO + LoRA), resumable per round."
    )(evolve)


def evolve(
    out: Path = typer.Option(..., "--out", help="run folder (rounds/, evolve.jsonl, evolution.png)"),
    mesh: Path | None = typer.Option(None, "--mesh", help="evolve on one object mesh"),
    dataset: str | None = typer.Option(None, "--dataset", help="evolve on a dataset: multidex, dexgraspnet or dga"),
    root: Path | None = typer.Option(None, "--root", help="dataset folder (with --dataset)"),
    split: str = typer.Option("test", "--split"),
    objects: int | None = typer.Option(None, "--objects", min=1, help="use the first N objects of the dataset"),
    mode: str = typer.Option(_D.mode, "--mode", help="per-object (one adapter each) or dataset (one adapter)"),
    scale: float = typer.Option(1.0, "--scale", help="mesh scale (with --mesh)"),
    rounds: int = typer.Option(
        _D.rounds,
        "--rounds",
        help="rounds after round 0 (the starting model's held-out evaluation); "
        "with --preference human: at most this many labelled batches",
    ),
    steps: int = typer.Option(_D.steps, "--steps", help="K sampling steps (≥ 2)"),
    num: int = typer.Option(_D.num, "--num", help="grasps sampled per object per round"),
    preference: str = typer.Option("sim", "--preference", help="sim, human or region:…"),
    store: Path | None = typer.Option(None, "--store", help="labelling store (with --preference human)"),
    hand: str = typer.Option(
        "shadow", "--hand", help="the hand to evolve: shadow, leap or allegro (--model must be that hand's)"
    ),
    model: Path | None = typer.Option(
        None, "--model", help="consistency model folder (default: the --hand's shipped one)"
    ),
    beta: float = typer.Option(_D.beta, "--beta"),
    n_ft: int = typer.Option(_D.n_ft, "--n-ft", help="finetuning passes per round"),
    lr: float = typer.Option(_D.lr, "--lr", help="round 1's learning rate (later rounds': --lr-rule)"),
    lr_rule: str = typer.Option(
        _D.lr_rule,
        "--lr-rule",
        help="how the lr moves between rounds: headroom (lr-max × the share of the last batch that missed "
        "the goal) or paper (×lr-down after a gain, ×lr-up after a loss)",
    ),
    lr_max: float = typer.Option(_D.lr_max, "--lr-max", help="the largest learning rate either rule gives"),
    lr_down: float = typer.Option(
        _D.lr_down, "--lr-down", help="the adaptive lr's factor after a round whose goal rate rose (1: never lower it)"
    ),
    lr_up: float = typer.Option(
        _D.lr_up, "--lr-up", help="the adaptive lr's factor after a round whose goal rate fell"
    ),
    loss: str = typer.Option(_D.loss, "--loss", help="hpo or dpo (paired Diffusion-DPO)"),
    target: str = typer.Option(
        _D.target,
        "--target",
        help="what each step's Gaussian scores: next (the step's next sample, "
        "the paper's HPO) or endpoint (the trajectory's final grasp)",
    ),
    reference: str = typer.Option(
        _D.reference,
        "--reference",
        help="what the log-ratios are taken against: base (the network "
        "with the adapter disabled, the paper's) or previous (the policy at the start of each round)",
    ),
    kl: float = typer.Option(
        _D.kl, "--kl", help="weight of the KL penalty that keeps the policy near the reference (0: off)"
    ),
    anchor: float = typer.Option(
        _D.anchor,
        "--anchor",
        help="weight of a KL penalty to the base network besides the one to the reference "
        "(with --reference previous: the tether that keeps the moving policy near the base; 0: off)",
    ),
    depth_tether: float = typer.Option(
        _D.depth_tether,
        "--depth-tether",
        help="weight (per mm) of the penalty on each step's estimate for going deeper into the object than "
        "the base network's estimate at the same state (0: off)",
    ),
    pull: float = typer.Option(
        _D.pull,
        "--pull",
        help="weight of the pull of each step's consistency estimate towards a preferred grasp "
        "(its own, or the nearest one for a non-preferred trajectory; 0: off, the paper's loss alone)",
    ),
    pull_to: str = typer.Option(
        _D.pull_to,
        "--pull-to",
        help="what the pull aims at: sample (the preferred trajectories' final samples) or judged "
        "(the poses the judge saw, after the projection)",
    ),
    top_k: int = typer.Option(_D.top_k, "--top-k", help="sim rule: at most this many preferred per batch"),
    labels: str = typer.Option(
        _D.labels,
        "--labels",
        help="sim rule: top-k (the anchor: least depth among the successes) or graded "
        "(successes ranked by v2's displacement, rotation and drift; depth never rewarded)",
    ),
    depth_weight: float = typer.Option(
        _D.depth_weight,
        "--depth-weight",
        help="graded rule: how much a grasp's depth (as a share of the judge's bound) lowers its score",
    ),
    project: int = typer.Option(
        _D.project,
        "--project",
        min=0,
        help="projection steps out of the object of the labelled and held-out grasps (what `grasp` outputs; "
        "the scored transitions stay the raw samples; 0: judge the raw samples)",
    ),
    collapse_band: float = typer.Option(
        _D.collapse_band,
        "--collapse-band",
        help="roll the adapter back and lower the lr when a training batch's success falls this many "
        "standard errors below the first round's (0: never)",
    ),
    replay: int = typer.Option(
        _D.replay,
        "--replay",
        help="also finetune on the labelled batches of this many earlier rounds (0: this round's only)",
    ),
    no_guidance: bool = typer.Option(False, "--no-guidance"),
    explore: float | None = typer.Option(
        None,
        "--explore",
        help="guidance strength λ (0–1) of the training rounds' sampling; "
        "λ < 1 keeps part of each step's noise as exploration (default: as the held-out sampling)",
    ),
    table: bool = typer.Option(
        _D.table,
        "--table",
        help="a table under every object (normal +z of its frame): the samples keep the hand above it and the "
        "shake test that labels and evaluates them is the protocol's tabletop variant (v3-table: lift 10 cm)",
    ),
    table_height: float | None = typer.Option(
        _D.table_height,
        "--table-height",
        help="with --table: its height in the object frame, m (default: each mesh's lowest vertex)",
        show_default=False,
    ),
    no_eval: bool = typer.Option(False, "--no-eval", help="skip the held-out evaluation each round"),
    eval_num: int = typer.Option(
        _D.eval_num, "--eval-num", help="held-out grasps per object each round (the same seeds every round)"
    ),
    seed: int = typer.Option(
        _D.seed,
        "--seed",
        help="seed of the training samples, the adapter and its dropout (0 … 2^63 − 1; "
        "the held-out sample is the same whatever it is)",
    ),
) -> None:
    from evograsp.errors import InputError
    from evograsp.hpo import evolve_runs, plan_runs, sim_evaluator
    from evograsp.hpo.evolve import table_of
    from evograsp.hpo.hands import hand_model
    from evograsp.hpo.preferences import parse_preference
    from evograsp.paths import check_writable

    if (mesh is None) == (dataset is None):
        raise InputError("give exactly one of --mesh FILE or --dataset NAME --root PATH")
    if dataset is not None and root is None:
        raise InputError("--dataset needs --root PATH")
    if mesh is not None and (root is not None or objects is not None):
        raise InputError("--root and --objects go with --dataset, not with --mesh")
    cfg = EvolveConfig(
        rounds=rounds,
        steps=steps,
        num=num,
        beta=beta,
        n_ft=n_ft,
        lr=lr,
        lr_rule=lr_rule,
        lr_max=lr_max,
        lr_down=lr_down,
        lr_up=lr_up,
        loss=loss,
        kl=kl,
        anchor=anchor,
        depth_tether=depth_tether,
        pull=pull,
        pull_to=pull_to,
        replay=replay,
        eval_num=eval_num,
        guided=not no_guidance,
        explore=explore,
        target=target,
        reference=reference,
        seed=seed,
        mode=mode,
        top_k=top_k,
        labels=labels,
        depth_weight=depth_weight,
        project=project,
        collapse_band=collapse_band,
        table=table,
        table_height=table_height,
    )
    # the hand's model (its shipped one unless given): an unknown hand, or a --model of another hand, is one
    # line before anything is written
    base = hand_model(model, hand)
    check_writable(out, "--out", folder=True)
    # the labels and the held-out judge are the model's hand's (the evolver binds them to it)
    source = parse_preference(preference, store, top_k, labels, depth_weight, table=table_of(cfg))
    evaluator = None if no_eval else sim_evaluator(table=table_of(cfg))
    plans = plan_runs(_objects(mesh, scale, dataset, root, split, objects), cfg.mode, out)
    results = evolve_runs(base, plans, cfg, lambda plan: source, lambda plan: evaluator)
    if preference == "human":  # one round per labelled, unused batch of the store, not fresh samples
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
        return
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
