"""``evograsp eval``: shake-test grasps in MuJoCo and report Suc.6, Suc.1, Pen., diversity (and, with
``--json``, every grasp's verdict in file order)."""

from __future__ import annotations

from pathlib import Path

import typer

from evograsp.errors import InputError

FORMAT_HELP = (
    "dataset layout: multidex (DexGrasp-Anything MultiDex_UR), dexgraspnet (raw), dga (DexGrasp-Anything .pt), "
    "dexgraspbench (its grasp folder: <object>/scaleXXX_pose000/<i>.npy), grasps (a canonical grasp file as --root)"
)
HAND_HELP = (
    "the hand whose grasps these are: shadow, leap or allegro (a grasp file records its own; a DexGraspBench "
    "folder is read as this hand's)"
)


def register(app: typer.Typer) -> None:
    app.command("eval")(eval_grasps)


def eval_grasps(
    grasps: Path | None = typer.Argument(None, help="canonical grasp file (.safetensors)", show_default=False),
    format: str | None = typer.Option(None, "--format", help=FORMAT_HELP),
    root: Path | None = typer.Option(None, "--root", help="dataset folder (with --format)"),
    split: str = typer.Option("all", "--split", help="all, train or test (with --format)"),
    limit: int | None = typer.Option(None, "--limit", help="at most N grasps per object"),
    json_out: Path | None = typer.Option(None, "--json", help="also write the results as JSON"),
    workers: int | None = typer.Option(None, "--workers", help="worker processes (default: one per core)"),
    protocol: str | None = typer.Option(
        None, "--protocol", help="protocol version (default: the current one; see docs/EVAL.md)", show_default=False
    ),
    backend: str = typer.Option("process", "--backend", help="process (local) or ray (needs the ray extra)"),
    table: bool | None = typer.Option(
        None,
        "--table/--no-table",
        help="judge on a table under each object: the protocol's tabletop variant (v3 → v3-table: the object rests "
        "on it, the hand executes and lifts 10 cm), or free-floating; default: as the grasp file records",
        show_default=False,
    ),
    table_height: float | None = typer.Option(
        None,
        "--table-height",
        help="with --table: its height in the object frame, m (default: each mesh's lowest vertex)",
        show_default=False,
    ),
    hand: str = typer.Option("shadow", "--hand", help=HAND_HELP),
) -> None:
    """Shake-test grasps: a canonical grasp file, or a dataset with --format and --root."""
    from evograsp.console import print_table, write_json
    from evograsp.data import load_for_hand
    from evograsp.data.table import check_table_flags, resolve_table
    from evograsp.paths import check_writable
    from evograsp.sim import evaluate_set, get_protocol

    if (grasps is None) == (format is None):
        raise InputError("give either a grasp file or --format with --root, not both")
    if format is not None and root is None:
        raise InputError("--format needs --root (the dataset folder)")
    if limit is not None and limit < 1:
        raise InputError(f"--limit must be at least 1, got {limit}")
    check_table_flags(table, table_height)
    proto = get_protocol(protocol)
    if json_out is not None:
        check_writable(json_out, "--json")
    if grasps is not None:
        data = load_for_hand("grasps", grasps, hand, limit=limit, where=str(grasps))
        source = str(grasps)
    else:
        data = load_for_hand(format, root, hand, split=split, limit=limit)
        source = f"{format}:{root} ({split})"
    tab = resolve_table(data.info, table, table_height)
    if tab is None:
        data.info.pop("table", None)  # --no-table: free-floating, whatever the file records
    res = evaluate_set(data, protocol=proto, workers=workers, backend=backend, hand=data.hand, table=tab)
    proto = res.protocol  # with a table: the tabletop variant
    summary = res.summary()

    cols = ["object", "grasps", "Suc.6", "Suc.1", "Pen. mm", "Pen. ok mm", "diversity", "contacts", "drift mm", "note"]
    keys = ("num_grasps", "suc6", "suc1", "pen_mm", "pen_success_mm", "diversity", "contacts", "squeeze_drift_mm")

    def row(name, s):
        return [name, *(s[k] for k in keys), _note(s)]

    rows = [row(n, s) for n, s in summary["objects"].items()]
    rows.append(row("ALL", summary))
    title = f"shake test {proto.version}: {summary['num_grasps']} grasps of {source}, {data.hand} hand"
    print_table(cols, rows, title=title)
    dirs = summary["directions"]
    if proto.tabletop:
        heights = ", ".join(f"{n} z = {r.table:.4f} m" for n, r in res.objects.items() if r.table is not None)
        lift = f"lifted {proto.lift_distance * 100:g} cm"
        print(f"on a table ({heights}): {lift}; hand under it: {summary['under_table']:.3f}")
    else:
        print("per direction: " + "  ".join(f"{k} {v:.3f}" for k, v in dirs.items()))
    print(
        f"{summary['grasps_per_s']:.2f} grasps/s on {summary['workers']} workers "
        f"({summary['grasps_per_s_per_worker']:.2f} per worker), {summary['seconds']:.1f} s"
    )
    for name, err in summary["errors"].items():
        print(f"not simulated ({name}): {err}")
    if summary["skipped_objects"]:
        print(f"skipped (no mesh): {', '.join(summary['skipped_objects'])}")
    if json_out:
        summary["source"] = source
        summary["hand"] = data.hand
        summary["grasps"] = res.verdicts()
        write_json(json_out, summary)
        print(f"wrote {json_out}")


def _note(s: dict) -> str:
    notes = []
    if s.get("error"):
        notes.append("ERROR")
    for key, label in (("num_invalid", "invalid"), ("num_clamped", "clamped"), ("num_unstable", "unstable")):
        if s.get(key):
            notes.append(f"{s[key]} {label}")
    return ", ".join(notes)
