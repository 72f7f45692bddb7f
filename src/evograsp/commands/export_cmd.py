"""``evograsp export``: grasps out of evograsp's format, for another benchmark or a robot."""

from __future__ import annotations

from pathlib import Path

import typer

from evograsp.errors import InputError

#: dexgraspbench writes a folder; json and npz (robot trajectories, sim/trajectory.py) write one file
EXPORT_FORMATS = ("dexgraspbench", "json", "npz")
FILE_FORMATS = ("json", "npz")


def register(app: typer.Typer) -> None:
    app.command("export")(export)


def export(
    grasps: Path = typer.Argument(..., help="canonical grasp file (.safetensors)", show_default=False),
    format: str = typer.Option(
        "dexgraspbench",
        "--format",
        help="dexgraspbench: DexGraspBench's grasp folder (<object>/scaleXXX_pose000/<i>.npy) with its pre-grasp "
        "and squeeze, for its task=eval; json: one object's grasps as robot trajectories (pre-grasp, grasp, "
        "squeeze with their times, shaped like ROS JointTrajectory; docs/FORMAT.md); npz: the same as arrays",
    ),
    out: Path = typer.Option(
        ...,
        "--out",
        help="folder to write (new or empty) for dexgraspbench; new file for json, npz",
        show_default=False,
    ),
    protocol: str | None = typer.Option(
        None,
        "--protocol",
        help="the protocol whose pre-grasp and squeeze a grasp without its own gets (default: the current one)",
        show_default=False,
    ),
    object_name: str | None = typer.Option(
        None,
        "--object",
        help="json, npz: the object whose grasps to write (needed when the file holds several)",
        show_default=False,
    ),
    table: bool | None = typer.Option(
        None,
        "--table/--no-table",
        help="json, npz: a table under the object (its height and a lift point after the squeeze; the protocol's "
        "tabletop variant), or none; default: as the grasp file records",
        show_default=False,
    ),
    table_height: float | None = typer.Option(
        None,
        "--table-height",
        help="with --table: its height in the object frame, m (default: the mesh's lowest vertex)",
        show_default=False,
    ),
    hand: str = typer.Option(
        "shadow", "--hand", help="the hand whose grasps the file holds (it records its own): shadow, leap or allegro"
    ),
) -> None:
    """Write grasps in another tool's format (the waypoints are the ones the judge executes)."""
    from evograsp.data import load_for_hand
    from evograsp.data.table import check_table_flags, resolve_table
    from evograsp.paths import check_writable
    from evograsp.sim import get_protocol

    if format not in EXPORT_FORMATS:
        raise InputError(f"unknown export format '{format}' (use one of {', '.join(EXPORT_FORMATS)})")
    check_table_flags(table, table_height)
    if table is not None and format not in FILE_FORMATS:
        raise InputError(f"--table is for --format {' or '.join(FILE_FORMATS)}; dexgraspbench's folder has no table")
    if format in FILE_FORMATS:
        if out.exists():
            raise InputError(f"{out} exists: export --format {format} writes a new file")
        check_writable(out, "--out")
    else:
        if object_name is not None:
            formats = " or ".join(FILE_FORMATS)
            raise InputError(f"--object is for --format {formats}; dexgraspbench writes every object")
        if out.exists() and (not out.is_dir() or any(out.iterdir())):
            raise InputError(f"{out} exists and is not an empty folder: export into a new one")
        check_writable(out, "--out", folder=True)
    proto = get_protocol(protocol)
    data = load_for_hand("grasps", grasps, hand, where=str(grasps))  # before anything is written
    if format in FILE_FORMATS:
        from evograsp.sim.trajectory import export_trajectories

        tab = resolve_table(data.info, table, table_height)
        if tab is None:
            data.info.pop("table", None)  # --no-table: free-floating, whatever the file records
        traj = export_trajectories(data, out, format, proto, object_name, tab)
        print(
            f"wrote {len(traj)} trajectories of {traj.object_name} ({', '.join(traj.point_names)} at "
            f"{', '.join(f'{t:g}' for t in traj.time_from_start)} s; {traj.waypoints}) to {out}"
        )
        return
    from evograsp.sim.export import export_dexgraspbench

    index = export_dexgraspbench(data, out, proto)
    print(
        f"wrote {len(index['grasps'])} grasps of the {data.hand} hand to {out} ({index['waypoints']}); "
        f"index: {out / 'index.json'}"
    )
