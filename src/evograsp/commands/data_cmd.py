"""``evograsp data check|convert``."""

from __future__ import annotations

from pathlib import Path

import typer

data_app = typer.Typer(help="Benchmark datasets: check and convert.", no_args_is_help=True)

FORMAT_HELP = "dataset layout: multidex (DexGrasp-Anything MultiDex_UR), dexgraspnet (raw), dga (DexGrasp-Anything .pt)"


def register(app: typer.Typer) -> None:
    app.add_typer(data_app, name="data")


@data_app.command("check")
def check(
    format: str = typer.Option(..., "--format", help=FORMAT_HELP),
    root: Path = typer.Option(..., "--root", help="dataset folder"),
    split: str = typer.Option("all", "--split", help="all, train or test"),
    limit: int | None = typer.Option(None, "--limit", min=1, help="at most N grasps per object"),
    json_out: Path | None = typer.Option(None, "--json", help="also write the statistics as JSON"),
) -> None:
    """Convert a dataset and print per-object penetration, contact and joint-limit statistics."""
    from evograsp.console import print_table, write_json
    from evograsp.data import load_dataset
    from evograsp.data.check import check_grasps

    grasps = load_dataset(format, root, split=split, limit=limit)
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
    print_table(cols, rows, title=f"{format} {split}: {res['num_grasps']} grasps, {res['num_objects']} objects")
    if res["skipped_objects"]:
        print(f"skipped (no mesh): {', '.join(res['skipped_objects'])}")
    res.update({"format": format, "root": str(root), "split": split})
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
) -> None:
    """Convert a dataset into one canonical grasp file."""
    from evograsp.data import load_dataset

    grasps = load_dataset(format, root, split=split, limit=limit)
    grasps.save(out)
    print(f"wrote {len(grasps)} grasps of {len(grasps.objects)} objects to {out}")
