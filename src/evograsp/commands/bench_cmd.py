"""``evograsp bench``: reproduce the paper's result structure on our data and protocol."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import typer

from evograsp.commands.options import config_options
from evograsp.evolution.config import EvolveConfig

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


#: the settings of the evolution benchmarks that ``bench`` exposes, each as ``--evolution-`` + its name
#: (``--evolution-top-k`` ↔ ``top_k``), written once in EvolveConfig; their rounds, grasps and held-out
#: grasps are the benchmarks' sizes (:class:`~evograsp.benchmarks.suite.Sizes`), their seeds ``--evolution-seeds``
BENCH_FIELDS = (
    "eval_every",
    "steps",
    "labels",
    "top_k",
    "project",
    "mode",
    "target",
    "reference",
    "kl",
    "pull",
    "anchor",
    "depth_tether",
    "depth_weight",
    "pull_to",
    "lr_rule",
    "lr",
    "lr_max",
)

# the command's own options: what to run, on which models and data, and the evolution benchmarks' seeds
_OUT = typer.Option(Path("bench/results"), "--out", help="results folder (JSON + markdown + plots)")
_QUICK = typer.Option(False, "--quick", help="a smaller run (3 objects, 8 grasps, 2 rounds)")
_ONLY = typer.Option(None, "--only", help="comma-separated subset of the benchmarks")
_ROOT = typer.Option(None, "--root", help="MultiDex_UR folder (default: from the data roots)")
_DGN = typer.Option(None, "--dexgraspnet-root", help="DexGraspNet sample for the cross-dataset check")
_HAND = typer.Option(
    "shadow", "--hand", help="the hand benchmarked: shadow, leap or allegro (every model must be that hand's)"
)
_TEACHER = typer.Option(None, "--teacher", help="teacher model (default: the --hand's shipped one)")
_CM = typer.Option(None, "--cm", help="consistency model (default: the --hand's shipped one)")
_CM_PLAIN = typer.Option(
    None,
    "--cm-plain",
    help="CM distilled without physics (Table 2; default: "
    "bench/checkpoints/cm_no_pgd of the current directory, if there)",
)
_CM_DEGRADED = typer.Option(
    None,
    "--cm-degraded",
    help="CM of the degraded teacher (Fig. 6; default: "
    "bench/checkpoints/cm_degraded of the current directory, if there)",
)
_REPORT = typer.Option(
    None,
    "--report",
    help="also write the results page (e.g. docs/RESULTS.md) from the --out folder's JSON: current numbers "
    "only, each target met or missed as computed from them",
    show_default=False,
)
_REPORT_ONLY = typer.Option(False, "--report-only", help="write --report from the JSON already there; run nothing")
_WORKERS = typer.Option(None, "--workers", min=1, help="simulation processes (default: cores)")
_PROTOCOL = typer.Option(
    None,
    "--protocol",
    help="shake-test protocol of every benchmark (default: the current one; v1 for the paper-shaped rows)",
    show_default=False,
)
_ROUNDS = typer.Option(None, "--rounds", min=1, help="evolution rounds (default: 10; --quick: 2)")
_SEED = typer.Option(
    None,
    "--evolution-seed",
    help="one seed of the evolution runs' training samples and adapters (the held-out seeds stay the "
    "same); default: --evolution-seeds",
    show_default=False,
)
_SEEDS = typer.Option(
    None,
    "--evolution-seeds",
    help="comma-separated seeds of the evolution, degraded and region benchmarks, run in turn and "
    "reported as mean ± standard error with each seed's gain (default: 0,1,2; --quick: 0)",
    show_default=False,
)
_OBJECT_SET = typer.Option(
    "evaluation",
    "--evolution-objects",
    help="object set of the evolution, degraded and region benchmarks: evaluation (MultiDex test, "
    "DexGraspNet sample, held-out procedural; the default), tuning (training objects only: for choosing "
    "settings) or multidex (the six MultiDex test objects of the benchmarks before 2026-12-16)",
)


@config_options(EvolveConfig, BENCH_FIELDS, prefix="evolution-", options={"top_k": {"min": 1}})
def bench(
    out: Path = _OUT,
    quick: bool = _QUICK,
    only: str | None = _ONLY,
    root: Path | None = _ROOT,
    dexgraspnet_root: Path | None = _DGN,
    hand: str = _HAND,
    teacher: Path | None = _TEACHER,
    cm: Path | None = _CM,
    cm_plain: Path | None = _CM_PLAIN,
    cm_degraded: Path | None = _CM_DEGRADED,
    workers: int | None = _WORKERS,
    protocol: str | None = _PROTOCOL,
    rounds: int | None = _ROUNDS,
    evolution_seed: int | None = _SEED,
    evolution_seeds: str | None = _SEEDS,
    evolution_objects: str = _OBJECT_SET,
    report: Path | None = _REPORT,
    report_only: bool = _REPORT_ONLY,
    cfg: EvolveConfig = None,  # the evolution benchmarks' settings, from the options of BENCH_FIELDS
) -> None:
    from evograsp.benchmarks import suite
    from evograsp.hand import get_hand
    from evograsp.paths import check_writable, find_data
    from evograsp.sim import get_protocol

    if report_only:
        return _write_report(out, report, required=True)
    names = _benchmarks(only)
    protocol = get_protocol(protocol).version  # an unknown version fails here, before any benchmark
    hand = get_hand(hand).name  # and an unknown hand
    check_writable(out, "--out", folder=True)
    if report is not None:
        check_writable(report, "--report")  # before hours of benchmarks, not after
    seeds = _seeds(evolution_seeds, evolution_seed, quick)
    _check_object_set(evolution_objects)
    for s in seeds:  # each seed is checked where the settings live, before any benchmark starts
        replace(cfg, seed=s)
    models = _models(hand, names, teacher, cm, cm_plain, cm_degraded, root, dexgraspnet_root)
    dgn = dexgraspnet_root or find_data("dexgraspnet_sample")
    if dgn is None and "cross_dataset" in names:
        print("cross_dataset skipped: no dexgraspnet_sample (pass --dexgraspnet-root or set EVOGRASP_DATA)")
    summary = suite.run(
        models,
        out,
        replace(cfg, seed=seeds[0]),
        quick=quick,
        only=names,
        root=root,
        dexgraspnet_root=dgn,
        workers=workers,
        rounds=rounds,
        protocol=protocol,
        evolution_seeds=tuple(seeds),
        evolution_objects=evolution_objects,
    )
    _finish(out, names, summary["benchmarks"], report)


def _finish(out: Path, names: tuple[str, ...], done: list[str], report: Path | None) -> None:
    """Print the results, say what was skipped, and write the results page if asked."""
    print((out / "results.md").read_text())
    skipped = [n for n in names if n not in done]
    if skipped:
        print(f"skipped (model or data missing): {', '.join(skipped)}")
    print(f"results in {out}")
    _write_report(out, report)


def _write_report(out: Path, report: Path | None, required: bool = False) -> None:
    """Write the results page ``report`` from ``out``'s JSON (:mod:`evograsp.benchmarks.report`)."""
    from evograsp.benchmarks import report as page
    from evograsp.errors import InputError
    from evograsp.paths import check_writable

    if report is None:
        if required:
            raise InputError("--report-only needs --report PATH: the page to write")
        return
    if not out.is_dir():
        raise InputError(f"--out {out}: no such folder of results")
    check_writable(report, "--report")
    print(f"wrote {page.write(out, report)}")


def _benchmarks(only: str | None) -> tuple[str, ...]:
    """The benchmarks ``--only`` names (all of them without it); an unknown name is one line."""
    from evograsp.benchmarks import suite
    from evograsp.errors import InputError

    names = tuple(n.strip() for n in only.split(",")) if only else suite.BENCHMARKS
    unknown = [n for n in names if n not in suite.BENCHMARKS]
    if unknown:
        raise InputError(f"unknown benchmark(s) {unknown}; choose from {', '.join(suite.BENCHMARKS)}")
    return names


def _check_object_set(name: str) -> None:
    from evograsp.benchmarks.evolution_objects import OBJECT_SETS
    from evograsp.errors import InputError

    if name not in OBJECT_SETS:
        raise InputError(f"--evolution-objects must be one of {', '.join(OBJECT_SETS)}, got {name!r}")


def _models(hand: str, names: tuple[str, ...], teacher, cm, cm_plain, cm_degraded, root, dexgraspnet_root):
    """The benchmarked models of ``hand`` (:class:`~evograsp.benchmarks.suite.Models`): its shipped ones
    unless given; a given folder that is not there, or a model of another hand, is one line."""
    from evograsp.benchmarks import suite
    from evograsp.evolution.hands import hand_model

    for option, given in (
        ("--teacher", teacher),
        ("--cm", cm),
        ("--cm-plain", cm_plain),
        ("--cm-degraded", cm_degraded),
        ("--root", root),
        ("--dexgraspnet-root", dexgraspnet_root),
    ):
        _must_exist(option, given)  # here, not once a benchmark has written its first results
    teacher = hand_model(teacher, hand, "teacher", "--teacher")
    cm = hand_model(cm, hand, "consistency", "--cm")
    plain = _extra_model("table2", cm_plain, names, hand)
    degraded = _extra_model("degraded", cm_degraded, names, hand)
    return suite.Models(str(teacher), str(cm), str(plain) if plain else None, str(degraded) if degraded else None)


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
    from evograsp.evolution.hands import check_hand, model_hand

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
