"""``evograsp export``: grasps out of evograsp's format, for another benchmark or a robot."""

from __future__ import annotations

from pathlib import Path

import typer

from evograsp.errors import InputError

EXPORT_FORMATS = ("dexgraspbench",)


def register(app: typer.Typer) -> None:
    app.command("export")(export)


def export(
    grasps: Path = typer.Argument(..., help="canonical grasp file (.safetensors)", show_default=False),
    format: str = typer.Option(
        "dexgraspbench",
        "--format",
        help="dexgraspbench: DexGraspBench's grasp folder (<object>/scaleXXX_pose000/<i>.npy) with its pre-grasp "
        "and squeeze, for its task=eval",
    ),
    out: Path = typer.Option(..., "--out", help="folder to write (new or empty)", show_default=False),
    protocol: str | None = typer.Option(
        None,
        "--protocol",
        help="the protocol whose pre-grasp and squeeze a grasp without its own gets (default: the current one)",
        show_default=False,
    ),
) -> None:
    """Write grasps in another tool's format (the waypoints are the ones the judge executes)."""
    from evograsp.data import GraspSet
    from evograsp.paths import check_writable
    from evograsp.sim import get_protocol
    from evograsp.sim.export import export_dexgraspbench

    if format not in EXPORT_FORMATS:
        raise InputError(f"unknown export format '{format}' (use one of {', '.join(EXPORT_FORMATS)})")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError(f"{out} exists and is not an empty folder: export into a new one")
    check_writable(out, "--out", folder=True)
    proto = get_protocol(protocol)
    data = GraspSet.load(grasps)
    index = export_dexgraspbench(data, out, proto)
    print(f"wrote {len(index['grasps'])} grasps to {out} ({index['waypoints']}); index: {out / 'index.json'}")
