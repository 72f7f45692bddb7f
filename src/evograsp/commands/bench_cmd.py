"""``evograsp bench``: reproduce the paper's result structure on our data and protocol."""

from __future__ import annotations

from pathlib import Path

import typer

from evograsp.hpo.config import EvolveConfig

_D = EvolveConfig()  # the evolution benchmarks' option defaults are the settings' own

#: where the extra models of Table 2 and Fig. 6 are looked for when not given: relative to the current
#: directory (a source checkout's root), never to this file, which in an installed wheel has no bench/ beside it
EXTRA_CHECKPOINTS = Path("bench") / "checkpoints"
#: benchmark → (option, default folder name under EXTRA_CHECKPOINTS, what the model is)
EXTRA_MODELS = {
    "table2": ("--cm-plain", "cm_no_pgd", "the consistency model distilled without physics"),
    "degraded": ("--cm-degraded", "cm_degraded", "the consistency model of the degraded teacher"),
}


def register(app: typer.Typer) -> None:
    app.command(
        "bench",
        help="Run the benchmarks (Table 1, pipelines: raw network vs default vs teacher, Table 2, steps curve, "
        "evolution, degraded model, region preference, hyperparameters, round timing, cross-dataset, generalization).",
    )(bench)


def bench(
    out: Path = typer.Option(Path("bench/results"), "--out", help="results folder (JSON + markdown + plots)"),
    quick: bool = typer.Option(False, "--quick", help="a smaller run (3 objects, 8 grasps, 2 rounds)"),
    only: str | None = typer.Option(None, "--only", help="comma-separated subset of the benchmarks"),
    root: Path | None = typer.Option(None, "--root", help="MultiDex_UR folder (default: from the data roots)"),
    dexgraspnet_root: Path | None = typer.Option(
        None, "--dexgraspnet-root", help="DexGraspNet sample for the cross-dataset check"
    ),
    hand: str = typer.Option(
        "shadow", "--hand", help="the hand benchmarked: shadow, leap or allegro (every model must be that hand's)"
    ),
    teacher: Path | None = typer.Option(None, "--teacher", help="teacher model (default: the --hand's shipped one)"),
    cm: Path | None = typer.Option(None, "--cm", help="consistency model (default: the --hand's shipped one)"),
    cm_plain: Path | None = typer.Option(
        None,
        "--cm-plain",
        help="CM distilled without physics (Table 2; default: "
        "bench/checkpoints/cm_no_pgd of the current directory, if there)",
    ),
    cm_degraded: Path | None = typer.Option(
        None,
        "--cm-degraded",
        help="CM of the degraded teacher (Fig. 6; default: "
        "bench/checkpoints/cm_degraded of the current directory, if there)",
    ),
    workers: int | None = typer.Option(None, "--workers", min=1, help="simulation processes (default: cores)"),
    evolution_eval_every: int = typer.Option(
        _D.eval_every,
        "--evolution-eval-every",
        help="held-out evaluation of the evolution benchmarks at round 0, every N rounds and the last",
        min=1,
    ),
    protocol: str | None = typer.Option(
        None,
        "--protocol",
        help="shake-test protocol of every benchmark (default: the current one; v1 for the paper-shaped rows)",
        show_default=False,
    ),
    rounds: int | None = typer.Option(None, "--rounds", min=1, help="evolution rounds (default: 10; --quick: 2)"),
    evolution_steps: int = typer.Option(
        _D.steps, "--evolution-steps", help="K sampling steps of the evolution benchmarks (≥ 2)"
    ),
    evolution_seed: int | None = typer.Option(
        None,
        "--evolution-seed",
        help="one seed of the evolution runs' training samples and adapters (the held-out seeds stay the "
        "same); default: --evolution-seeds",
        show_default=False,
    ),
    evolution_seeds: str | None = typer.Option(
        None,
        "--evolution-seeds",
        help="comma-separated seeds of the evolution, degraded and region benchmarks, run in turn and "
        "reported as mean ± standard error with each seed's gain (default: 0,1,2; --quick: 0)",
        show_default=False,
    ),
    evolution_objects: str = typer.Option(
        "evaluation",
        "--evolution-objects",
        help="object set of the evolution, degraded and region benchmarks: evaluation (MultiDex test, "
        "DexGraspNet sample, held-out procedural; the default), tuning (training objects only: for choosing "
        "settings) or multidex (the six MultiDex test objects of the benchmarks before 2026-12-16)",
    ),
    evolution_labels: str = typer.Option(
        _D.labels, "--evolution-labels", help="how shake-test outcomes become labels: top-k (the anchor) or graded"
    ),
    evolution_top_k: int = typer.Option(
        _D.top_k, "--evolution-top-k", min=1, help="most grasps preferred per object and batch"
    ),
    evolution_project: int = typer.Option(
        _D.project,
        "--evolution-project",
        min=0,
        help="projection steps out of the object applied to the labelled and held-out grasps (0: raw samples)",
    ),
    evolution_mode: str = typer.Option(
        _D.mode,
        "--evolution-mode",
        help="per-object (one adapter each) or dataset "
        "(one adapter on all the objects) for the evolution, degraded and hyper benchmarks",
    ),
    evolution_target: str = typer.Option(
        _D.target,
        "--evolution-target",
        help="what each scored step's Gaussian is evaluated at "
        "in the evolution benchmarks: next (the paper's HPO) or endpoint",
    ),
    evolution_reference: str = typer.Option(
        _D.reference,
        "--evolution-reference",
        help="the evolution benchmarks' reference "
        "policy: base (adapter disabled, the paper's) or previous (the policy at each round's start)",
    ),
    evolution_kl: float = typer.Option(
        _D.kl, "--evolution-kl", help="weight of the KL penalty of the evolution benchmarks (EvolveConfig.kl)"
    ),
    evolution_pull: float = typer.Option(
        _D.pull,
        "--evolution-pull",
        help="weight of the pull towards preferred grasps in "
        "the evolution benchmarks (EvolveConfig.pull; 0: off, the paper's loss alone)",
    ),
    evolution_anchor: float = typer.Option(
        _D.anchor,
        "--evolution-anchor",
        help="weight of the KL penalty to the base network in the evolution benchmarks (EvolveConfig.anchor)",
    ),
    evolution_depth_tether: float = typer.Option(
        _D.depth_tether,
        "--evolution-depth-tether",
        help="weight of the depth tether in the evolution benchmarks (EvolveConfig.depth_tether; 0: off)",
    ),
    evolution_depth_weight: float = typer.Option(
        _D.depth_weight,
        "--evolution-depth-weight",
        help="the graded labels' depth penalty in the evolution benchmarks (EvolveConfig.depth_weight)",
    ),
    evolution_pull_to: str = typer.Option(
        _D.pull_to,
        "--evolution-pull-to",
        help="what the pull aims at in the evolution benchmarks: sample or judged (EvolveConfig.pull_to)",
    ),
    evolution_lr_rule: str = typer.Option(
        _D.lr_rule,
        "--evolution-lr-rule",
        help="how the evolution benchmarks' lr moves between rounds: headroom or paper (EvolveConfig.lr_rule)",
    ),
    evolution_lr: float = typer.Option(_D.lr, "--evolution-lr", help="round 1's lr in the evolution benchmarks"),
    evolution_lr_max: float = typer.Option(
        _D.lr_max, "--evolution-lr-max", help="the largest lr of the evolution benchmarks (EvolveConfig.lr_max)"
    ),
) -> None:
    from evograsp.benchmarks import suite
    from evograsp.errors import InputError
    from evograsp.hand import get_hand
    from evograsp.hpo.hands import hand_model
    from evograsp.paths import check_writable, find_data
    from evograsp.sim import get_protocol

    names = tuple(n.strip() for n in only.split(",")) if only else suite.BENCHMARKS
    unknown = [n for n in names if n not in suite.BENCHMARKS]
    if unknown:
        raise InputError(f"unknown benchmark(s) {unknown}; choose from {', '.join(suite.BENCHMARKS)}")
    protocol = get_protocol(protocol).version  # an unknown version fails here, before any benchmark
    hand = get_hand(hand).name  # and an unknown hand
    check_writable(out, "--out", folder=True)
    from evograsp.benchmarks.evolution_objects import OBJECT_SETS

    seeds = _seeds(evolution_seeds, evolution_seed, quick)
    if evolution_objects not in OBJECT_SETS:
        raise InputError(f"--evolution-objects must be one of {', '.join(OBJECT_SETS)}, got {evolution_objects!r}")
    # the evolution settings are checked where they live, before any benchmark starts
    for s in seeds:
        EvolveConfig(seed=s)
    EvolveConfig(
        steps=evolution_steps,
        labels=evolution_labels,
        top_k=evolution_top_k,
        project=evolution_project,
        mode=evolution_mode,
        target=evolution_target,
        reference=evolution_reference,
        kl=evolution_kl,
        pull=evolution_pull,
        pull_to=evolution_pull_to,
        depth_weight=evolution_depth_weight,
        anchor=evolution_anchor,
        depth_tether=evolution_depth_tether,
        lr_rule=evolution_lr_rule,
        lr=evolution_lr,
        lr_max=evolution_lr_max,
    )
    for option, given in (
        ("--teacher", teacher),
        ("--cm", cm),
        ("--cm-plain", cm_plain),
        ("--cm-degraded", cm_degraded),
        ("--root", root),
        ("--dexgraspnet-root", dexgraspnet_root),
    ):
        _must_exist(option, given)  # here, not once a benchmark has written its first results
    # the hand's models: its shipped ones unless given, a given one of another hand refused in one line
    teacher = hand_model(teacher, hand, "teacher", "--teacher")
    cm = hand_model(cm, hand, "consistency", "--cm")
    plain = _extra_model("table2", cm_plain, names, hand)
    degraded = _extra_model("degraded", cm_degraded, names, hand)
    models = suite.Models(str(teacher), str(cm), str(plain) if plain else None, str(degraded) if degraded else None)
    dgn = dexgraspnet_root or find_data("dexgraspnet_sample")
    if dgn is None and "cross_dataset" in names:
        print("cross_dataset skipped: no dexgraspnet_sample (pass --dexgraspnet-root or set EVOGRASP_DATA)")
    summary = suite.run(
        models,
        out,
        quick=quick,
        only=names,
        root=root,
        dexgraspnet_root=dgn,
        workers=workers,
        rounds=rounds,
        evolution_steps=evolution_steps,
        evolution_seed=seeds[0],
        evolution_seeds=tuple(seeds),
        evolution_objects=evolution_objects,
        evolution_labels=evolution_labels,
        evolution_top_k=evolution_top_k,
        evolution_project=evolution_project,
        evolution_mode=evolution_mode,
        evolution_target=evolution_target,
        evolution_reference=evolution_reference,
        evolution_kl=evolution_kl,
        evolution_pull=evolution_pull,
        evolution_pull_to=evolution_pull_to,
        evolution_depth_weight=evolution_depth_weight,
        evolution_anchor=evolution_anchor,
        evolution_depth_tether=evolution_depth_tether,
        evolution_lr_rule=evolution_lr_rule,
        evolution_lr=evolution_lr,
        evolution_lr_max=evolution_lr_max,
        protocol=protocol,
        evolution_eval_every=evolution_eval_every,
    )
    print((out / "results.md").read_text())
    skipped = [n for n in names if n not in summary["benchmarks"]]
    if skipped:
        print(f"skipped (model or data missing): {', '.join(skipped)}")
    print(f"results in {out}")


#: the evolution benchmarks' seeds unless told (three: the gain is reported with its standard error)
DEFAULT_EVOLUTION_SEEDS = (0, 1, 2)


def _seeds(seeds: str | None, seed: int | None, quick: bool) -> list[int]:
    """The evolution benchmarks' seeds: ``--evolution-seeds``, else the one ``--evolution-seed``, else
    :data:`DEFAULT_EVOLUTION_SEEDS` (``--quick``: seed 0 only)."""
    from evograsp.errors import InputError

    if seeds is not None:
        try:
            out = [int(x) for x in seeds.split(",") if x.strip()]
        except ValueError:
            raise InputError(f"--evolution-seeds: comma-separated integers expected, got {seeds!r}") from None
        if not out or len(set(out)) != len(out):
            raise InputError(f"--evolution-seeds: distinct seeds expected, got {seeds!r}")
        if seed is not None and seed not in out:
            raise InputError("--evolution-seed and --evolution-seeds disagree: give one of them")
        return out
    if seed is not None:
        return [seed]
    return [DEFAULT_EVOLUTION_SEEDS[0]] if quick else list(DEFAULT_EVOLUTION_SEEDS)


def _must_exist(option: str, given: Path | None) -> None:
    from evograsp.errors import InputError

    if given is not None and not given.is_dir():
        raise InputError(f"{option} {given}: no such folder")


def _extra_model(benchmark: str, given: Path | None, names: tuple[str, ...], hand: str | None = None) -> Path | None:
    """The extra model of ``benchmark``: the one given, else the default folder when it is there; when
    it is not and the benchmark was asked for, one line says the benchmark is skipped. With ``hand``, a
    given model of another hand is refused (one line) and a default folder of another hand's is skipped."""
    from evograsp.hpo.hands import check_hand, model_hand

    option, folder, what = EXTRA_MODELS[benchmark]
    if given is not None:
        if hand is not None:
            check_hand(given, hand, option)
        return given
    default = EXTRA_CHECKPOINTS / folder
    if default.is_dir():
        own = None if hand is None else model_hand(default).name
        if own == hand:
            return default
        if benchmark in names:
            print(f"{benchmark} skipped: needs {what} of the {hand} hand (pass {option} DIR; {default} is {own}'s)")
        return None
    if benchmark in names:
        print(f"{benchmark} skipped: needs {what} (pass {option} DIR; {default} is not in the current directory)")
    return None
