"""``evograsp bench``: reproduce the paper's result structure on our data and protocol."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from evograsp.hpo.config import MODES, EvolveConfig

_D = EvolveConfig()  # the evolution benchmarks' option defaults are the settings' own


def register(app: typer.Typer) -> None:
    app.command("bench", help="Run the benchmarks (Table 1, Table 2, steps curve, evolution, degraded model, "
                              "region preference, hyperparameters, round timing, cross-dataset).")(bench)  # fmt: skip


def bench(
    out: Path = typer.Option(Path("bench/results"), "--out", help="results folder (JSON + markdown + plots)"),
    quick: bool = typer.Option(False, "--quick", help="a smaller run (3 objects, 8 grasps, 2 rounds)"),
    only: Optional[str] = typer.Option(None, "--only", help="comma-separated subset of the benchmarks"),
    root: Optional[Path] = typer.Option(None, "--root", help="MultiDex_UR folder (default: from the data roots)"),
    dexgraspnet_root: Optional[Path] = typer.Option(None, "--dexgraspnet-root", help="DexGraspNet sample for the cross-dataset check"),
    teacher: Optional[Path] = typer.Option(None, "--teacher", help="teacher model (default: shipped)"),
    cm: Optional[Path] = typer.Option(None, "--cm", help="consistency model (default: shipped)"),
    cm_plain: Optional[Path] = typer.Option(None, "--cm-plain", help="CM distilled without physics (Table 2)"),
    cm_degraded: Optional[Path] = typer.Option(None, "--cm-degraded", help="CM of the degraded teacher (Fig. 6)"),
    workers: Optional[int] = typer.Option(None, "--workers", help="simulation processes (default: cores)"),
    protocol: Optional[str] = typer.Option(None, "--protocol", help="shake-test protocol of every benchmark "
                                           "(default: the current one; v1 for the paper-shaped rows)", show_default=False),
    rounds: Optional[int] = typer.Option(None, "--rounds", help="evolution rounds (default: 10; --quick: 2)"),
    evolution_steps: int = typer.Option(_D.steps, "--evolution-steps", help="K sampling steps of the evolution benchmarks (≥ 2)"),
    evolution_seed: int = typer.Option(_D.seed, "--evolution-seed", help="seed of the evolution runs' training samples and adapters "
                                                                   "(the held-out seeds stay the same)"),
    evolution_mode: str = typer.Option(MODES[0], "--evolution-mode", help="per-object (one adapter each) or dataset "
                                       "(one adapter on all the objects) for the evolution, degraded and hyper benchmarks"),
    evolution_target: str = typer.Option(_D.target, "--evolution-target", help="what each scored step's Gaussian is evaluated at "
                                         "in the evolution benchmarks: next (the paper's HPO) or endpoint"),
    evolution_reference: str = typer.Option(_D.reference, "--evolution-reference", help="the evolution benchmarks' reference "
                                            "policy: base (adapter disabled, the paper's) or previous (the policy at each round's start)"),
    evolution_kl: float = typer.Option(_D.kl, "--evolution-kl", help="weight of the KL penalty of the evolution benchmarks "
                                       "(EvolveConfig.kl)"),
    evolution_pull: float = typer.Option(_D.pull, "--evolution-pull", help="weight of the pull towards preferred grasps in "
                                         "the evolution benchmarks (EvolveConfig.pull; 0: off, the paper's loss alone)"),
) -> None:
    from evograsp.benchmarks import suite
    from evograsp.errors import InputError
    from evograsp.models.shipped import shipped_model_path
    from evograsp.paths import find_data
    from evograsp.sim import get_protocol

    names = tuple(n.strip() for n in only.split(",")) if only else suite.BENCHMARKS
    unknown = [n for n in names if n not in suite.BENCHMARKS]
    if unknown:
        raise InputError(f"unknown benchmark(s) {unknown}; choose from {', '.join(suite.BENCHMARKS)}")
    extra = Path(__file__).resolve().parents[3] / "bench" / "checkpoints"
    plain = cm_plain or (extra / "cm_no_pgd" if (extra / "cm_no_pgd").is_dir() else None)
    degraded = cm_degraded or (extra / "cm_degraded" if (extra / "cm_degraded").is_dir() else None)
    models = suite.Models(str(teacher or shipped_model_path("teacher")), str(cm or shipped_model_path("consistency")),
                          str(plain) if plain else None, str(degraded) if degraded else None)  # fmt: skip
    dgn = dexgraspnet_root or find_data("dexgraspnet_sample")
    if rounds is not None and rounds < 1:
        raise InputError("--rounds must be at least 1")
    if evolution_steps < 2:
        raise InputError("--evolution-steps must be 2 or more (HPO scores the stochastic steps)")
    if evolution_mode not in MODES:
        raise InputError(f"--evolution-mode must be {' or '.join(MODES)}")
    protocol = get_protocol(protocol).version  # an unknown version fails here, before any benchmark
    # the evolution settings are checked where they live, before any benchmark starts
    EvolveConfig(target=evolution_target, reference=evolution_reference, kl=evolution_kl, pull=evolution_pull)
    summary = suite.run(models, out, quick=quick, only=names, root=root, dexgraspnet_root=dgn, workers=workers,
                        rounds=rounds, evolution_steps=evolution_steps, evolution_seed=evolution_seed,
                        evolution_mode=evolution_mode, evolution_target=evolution_target,
                        evolution_reference=evolution_reference, evolution_kl=evolution_kl,
                        evolution_pull=evolution_pull, protocol=protocol)  # fmt: skip
    print((out / "results.md").read_text())
    skipped = [n for n in names if n not in summary["benchmarks"]]
    if skipped:
        print(f"skipped (model or data missing): {', '.join(skipped)}")
    print(f"results in {out}")
