"""``evograsp data check|convert|relabel|synth|improve``."""

from __future__ import annotations

from pathlib import Path

import typer

from evograsp.synth.config import SYNTH_DEFAULTS as _SYNTH  # data synth's option defaults: the engine's own

data_app = typer.Typer(help="Datasets: check, convert, relabel; make them (synth, improve).", no_args_is_help=True)

FORMAT_HELP = (
    "dataset layout: multidex (DexGrasp-Anything MultiDex_UR), dexgraspnet (raw), dga (DexGrasp-Anything .pt), "
    "dexgraspbench (its grasp folder: <object>/scaleXXX_pose000/<i>.npy), grasps (a canonical grasp file as --root)"
)


def register(app: typer.Typer) -> None:
    app.add_typer(data_app, name="data")


@data_app.command("check")
def check(
    format: str = typer.Option(..., "--format", help=FORMAT_HELP),
    root: Path = typer.Option(..., "--root", help="dataset folder"),
    split: str = typer.Option("all", "--split", help="all, train or test"),
    limit: int | None = typer.Option(None, "--limit", min=1, help="at most N grasps per object"),
    json_out: Path | None = typer.Option(None, "--json", help="also write the statistics as JSON"),
    hand: str = typer.Option(
        "shadow",
        "--hand",
        help="the hand whose grasps these are (a DexGraspBench folder is read as this hand's): shadow, leap or allegro",
    ),
) -> None:
    """Convert a dataset and print per-object penetration, contact and joint-limit statistics."""
    from evograsp.console import print_table, write_json
    from evograsp.data import load_for_hand
    from evograsp.data.check import check_grasps
    from evograsp.paths import check_writable

    if json_out:
        check_writable(json_out, "--json")
    grasps = load_for_hand(format, root, hand, split=split, limit=limit)
    res = check_grasps(grasps)
    cols = ["object", "grasps", "pen median mm", "pen p95 mm", "contact ratio", "limit violations"]
    rows = [
        [
            n,
            o["num_grasps"],
            o["penetration_mm_median"],
            o["penetration_mm_p95"],
            o["contact_ratio"],
            o["limit_violations"],
        ]
        for n, o in res["objects"].items()
    ]
    rows.append(
        [
            "ALL",
            res["num_grasps"],
            res["penetration_mm_median"],
            res["penetration_mm_p95"],
            res["contact_ratio"],
            res["limit_violations"],
        ]
    )
    title = f"{format} {split}: {res['num_grasps']} grasps, {res['num_objects']} objects, {grasps.hand} hand"
    print_table(cols, rows, title=title)
    if res["skipped_objects"]:
        print(f"skipped (no mesh): {', '.join(res['skipped_objects'])}")
    res.update({"format": format, "root": str(root), "split": split, "hand": grasps.hand})
    if json_out:
        write_json(json_out, res)
        print(f"wrote {json_out}")


@data_app.command("convert")
def convert(
    format: str = typer.Option(..., "--format", help=FORMAT_HELP),
    root: Path = typer.Option(..., "--root", help="dataset folder"),
    out: Path = typer.Option(..., "--out", help="canonical grasp file to write (.safetensors)"),
    split: str = typer.Option("all", "--split", help="all, train or test"),
    limit: int | None = typer.Option(None, "--limit", min=1, help="at most N grasps per object"),
    hand: str = typer.Option(
        "shadow",
        "--hand",
        help="the hand whose grasps these are (a DexGraspBench folder is read as this hand's): shadow, leap or allegro",
    ),
) -> None:
    """Convert a dataset into one canonical grasp file."""
    from evograsp.data import load_for_hand
    from evograsp.paths import check_writable

    check_writable(out, "--out")
    grasps = load_for_hand(format, root, hand, split=split, limit=limit)  # its hand checked before writing
    grasps.save(out)
    print(f"wrote {len(grasps)} grasps of {len(grasps.objects)} objects to {out} ({grasps.hand} hand)")


@data_app.command("relabel")
def relabel(
    grasps: Path = typer.Argument(..., help="canonical grasp file to judge anew (e.g. a 'data synth' run's)"),
    out: Path = typer.Option(..., "--out", help="run folder (resumable: shards per object, grasps.safetensors)"),
    protocol: str | None = typer.Option(None, "--protocol", help="protocol of the judge (default: the current one)"),
    hand: str | None = typer.Option(None, "--hand", help="the hand the file must be of (default: the file's own)"),
    workers: int | None = typer.Option(None, "--workers", help="worker processes (default: one per core)"),
    backend: str = typer.Option("process", "--backend", help="process (local) or ray (needs the ray extra)"),
    fresh: bool = typer.Option(False, "--fresh", help="discard what --out holds and start over"),
) -> None:
    """Judge a grasp file anew with today's judge and keep the grasps that pass."""
    from evograsp.bounds import check_number
    from evograsp.paths import check_writable
    from evograsp.synth.relabel import relabel as run_relabel

    if workers is not None:
        check_number(workers, "--workers", low=1, integer=True)
    check_writable(out, "--out", folder=True)
    s = run_relabel(grasps, out, protocol, hand, workers=workers, backend=backend, fresh=fresh).summary
    before = "" if s["passed_before"] is None else f" (the file said {s['passed_before']})"
    print(
        f"{s['kept']} of {s['given']} {s['hand']} grasps pass {s['protocol']}{before}, "
        f"{s['finished']} of {s['objects']} objects; {len(s['skipped'])} skipped"
    )
    print(f"wrote {out / 'grasps.safetensors'}" if s["kept"] else "no grasp passes: no grasps.safetensors written")


@data_app.command("synth")
def synth(
    out: Path = typer.Option(..., "--out", help="run folder (resumable: shards per object, grasps.safetensors)"),
    meshes: Path | None = typer.Option(None, "--meshes", help="a folder of meshes (searched recursively)"),
    procedural: int = typer.Option(0, "--procedural", min=0, help="also N built-in procedural training objects"),
    procedural_start: int = typer.Option(0, "--procedural-start", min=0, help="index of the first procedural object"),
    scale: float = typer.Option(1.0, "--scale", help="factor from the --meshes' units to metres"),
    num: int = typer.Option(_SYNTH.num, "--num", min=1, help="grasps proposed per object and proposer"),
    proposer: list[str] = typer.Option(
        list(_SYNTH.proposers), "--proposer", help="model and/or optimizer (repeat the option)"
    ),
    model: Path | None = typer.Option(
        None, "--model", help="model folder of the model proposer, a --hand model (default: that hand's shipped one)"
    ),
    steps: int = typer.Option(_SYNTH.steps, "--steps", min=1, help="sampling steps of the model proposer"),
    project: int | None = typer.Option(None, "--project", min=0, help="projection steps out of the object"),
    optimizer_steps: int = typer.Option(_SYNTH.optimizer_steps, "--optimizer-steps", min=1),
    hand: str = typer.Option(_SYNTH.hand, "--hand", help="the hand whose grasps are made: shadow, leap or allegro"),
    protocol: str | None = typer.Option(None, "--protocol", help="protocol of the judge (default: the current one)"),
    seed: int = typer.Option(_SYNTH.seed, "--seed", min=0),
    workers: int | None = typer.Option(None, "--workers", help="worker processes (default: one per core)"),
    backend: str = typer.Option("process", "--backend", help="process (local) or ray (needs the ray extra)"),
    fresh: bool = typer.Option(False, "--fresh", help="discard what --out holds and start over"),
) -> None:
    """Make grasps for any meshes and procedural objects: propose, refine, judge, keep the successes."""
    from evograsp.bounds import check_number, check_scale
    from evograsp.console import print_table
    from evograsp.errors import InputError
    from evograsp.paths import check_writable
    from evograsp.sampling.defaults import DEFAULT_PROJECT_STEPS
    from evograsp.sim import get_protocol
    from evograsp.synth.engine import SynthConfig, check_proposers, check_resumable, synthesize
    from evograsp.synth.sources import mesh_objects, procedural_objects

    if meshes is None and procedural == 0:
        raise InputError("nothing to synthesise on: give --meshes DIR and/or --procedural N")
    # every option before anything is written (the procedural meshes go into --out)
    check_scale(scale, "--scale")
    if workers is not None:
        check_number(workers, "--workers", low=1, integer=True)
    check_writable(out, "--out", folder=True)
    cfg = SynthConfig(
        num=num,
        proposers=tuple(proposer),
        model=str(model) if model else "",
        steps=steps,
        project_steps=DEFAULT_PROJECT_STEPS if project is None else project,
        optimizer_steps=optimizer_steps,
        protocol=get_protocol(protocol).version,
        seed=seed,
        hand=hand,
    )
    check_proposers(cfg)  # the model proposer's model exists and is the --hand's, before anything is written
    objects = []
    if meshes is not None:
        found, excluded = mesh_objects(meshes, scale)
        if excluded:
            print(f"left out {len(excluded)} evaluation objects: {', '.join(excluded)}")
        objects += found
    check_resumable(out, cfg, fresh)  # before the procedural meshes are written into --out
    objects += procedural_objects("train", procedural, out / "meshes", procedural_start)
    res = synthesize(objects, out, cfg, workers=workers, backend=backend, fresh=fresh)
    s = res.summary
    rows = [[p, v["proposed"], v["kept"], v["success_rate"]] for p, v in s["proposers"].items()]
    print_table(
        ["proposer", "proposed", "kept", "success rate"], rows, title=f"{s['finished']} of {s['objects']} objects"
    )
    print(f"kept {s['kept']} grasps, {s['kept_per_cpu_s']:.3g} per CPU-second; {len(s['skipped'])} objects skipped")
    print(f"wrote {out / 'grasps.safetensors'}")


@data_app.command("improve")
def improve(
    out: Path = typer.Option(..., "--out", help="run folder (resumable: round<r>/synth, teacher, cm, eval)"),
    rounds: int = typer.Option(3, "--rounds", min=1),
    meshes: Path | None = typer.Option(None, "--meshes", help="a folder of meshes synthesised on in round 1"),
    num: int = typer.Option(48, "--num", min=1, help="grasps proposed per object"),
    procedural_first: int = typer.Option(200, "--procedural-first", min=0, help="procedural objects in round 1"),
    procedural_per_round: int = typer.Option(100, "--procedural-per-round", min=0, help="new ones each later round"),
    teacher_steps: int = typer.Option(1000, "--teacher-steps", min=1, help="teacher finetuning steps per round"),
    distill_steps: int = typer.Option(1000, "--distill-steps", min=1, help="distillation steps per round"),
    teacher: Path | None = typer.Option(None, "--teacher", help="starting teacher, a --hand model (default: shipped)"),
    cm: Path | None = typer.Option(None, "--cm", help="starting consistency model, a --hand model (default: shipped)"),
    root: Path | None = typer.Option(None, "--root", help="the dataset trained on beside the synthesised data"),
    format: str = typer.Option(
        "multidex",
        "--format",
        help="the --root dataset's layout (multidex: MultiDex_UR, ShadowHand grasps; grasps: a canonical grasp file "
        "of the --hand, e.g. a 'data synth' run's grasps.safetensors)",
    ),
    split: str = typer.Option("train", "--split", help="the --root dataset's split (all, train or test; grasps: all)"),
    hand: str = typer.Option("shadow", "--hand", help="the hand of every round: shadow, leap or allegro"),
    eval_grasps: int = typer.Option(32, "--eval-grasps", min=1, help="grasps per object of each round's benchmark"),
    no_eval: bool = typer.Option(False, "--no-eval", help="skip the per-round generalization benchmark"),
    seed: int = typer.Option(0, "--seed", min=0),
    workers: int | None = typer.Option(None, "--workers", help="worker processes (default: one per core)"),
    backend: str = typer.Option("process", "--backend", help="process (local) or ray (needs the ray extra)"),
) -> None:
    """Self-improvement rounds: synthesise with the current model, finetune on it, benchmark, repeat."""
    from evograsp.bounds import check_number
    from evograsp.console import print_table
    from evograsp.errors import InputError
    from evograsp.paths import check_writable, find_data
    from evograsp.synth.improve import ImproveConfig, self_improve
    from evograsp.synth.sources import mesh_objects

    if workers is not None:
        check_number(workers, "--workers", low=1, integer=True)
    check_writable(out, "--out", folder=True)
    data_root = root or (find_data("MultiDex_UR") if format == "multidex" else None)
    if data_root is None:
        raise InputError(
            "no --root given and no MultiDex_UR under the data roots (set EVOGRASP_DATA)"
            if format == "multidex"
            else f"--format {format} needs --root"
        )
    cfg = ImproveConfig(
        rounds=rounds,
        num=num,
        procedural_first=procedural_first,
        procedural_per_round=procedural_per_round,
        teacher_steps=teacher_steps,
        distill_steps=distill_steps,
        data_format=format,
        data_root=str(data_root),
        split=split,
        seed=seed,
        hand=hand,
    )
    found = []
    if meshes is not None:
        found, excluded = mesh_objects(meshes)
        if excluded:
            print(f"left out {len(excluded)} evaluation objects: {', '.join(excluded)}")

    def evaluate(cm_path: str, teacher_path: str, folder: Path) -> dict:
        from evograsp.benchmarks.generalization import generalization

        return generalization(cm_path, teacher_path, folder, eval_grasps, workers=workers)

    curve = self_improve(
        out,
        cfg,
        str(teacher) if teacher else None,
        str(cm) if cm else None,
        found,
        None if no_eval else evaluate,
        workers=workers,
        backend=backend,
    )
    rows = []
    for p in curve["rounds"]:
        e = p.get("eval")
        if e:
            judge = e.get("protocol", "v2")  # the default protocol's key (v2 before v3 was the default)
            md = e["sets"].get("multidex-test", {}).get(judge, {})
            rows.append([p["round"], e["unseen"][judge]["suc6"], e["unseen"][judge]["pen_mm"], md.get("suc6", "")])
    if rows:
        print_table(["round", "unseen Suc.6", "unseen Pen. mm", "MultiDex test Suc.6"], rows, title="self-improvement")
    print(f"wrote {out / 'curve.json'}")
