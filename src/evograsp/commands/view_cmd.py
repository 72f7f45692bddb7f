"""``evograsp view``: 3D views of a grasp file — self-contained HTML, GLB, or a served viewer."""

from __future__ import annotations

from pathlib import Path

import typer

from evograsp.commands.serving import PORTS, check_address


def register(app: typer.Typer) -> None:
    app.command(
        "view",
        help="Write a grasp file as self-contained HTML (--html) and/or GLB (--glb), or serve the viewer (--serve).",
    )(view)


def load_scenes(grasps: Path, object_name: str | None = None, limit: int | None = None, hand: str | None = None):
    """One scene per object of a canonical grasp file (labels / ``suc6`` / ``pen_mm`` extras shown, and the
    table its ``info["table"]`` records), drawn with the file's hand; ``hand`` (a ``--hand``): the hand the
    file must be of (None: whichever it records)."""
    from evograsp.data import GraspSet
    from evograsp.data.format import check_hand
    from evograsp.data.table import Table
    from evograsp.errors import InputError
    from evograsp.objects.mesh import load_mesh
    from evograsp.view import grasp_scene

    gs = GraspSet.load(grasps)
    if hand is not None:
        check_hand(gs, hand, grasps)
    table = Table.from_info(gs.info)
    chosen = [k for k, o in enumerate(gs.objects) if object_name in (None, o.name)]
    if not chosen:
        raise InputError(f"no object '{object_name}' in {grasps} (has: {', '.join(o.name for o in gs.objects)})")
    scenes = []
    for k in chosen:
        idx = gs.indices_of(k)[:limit]
        if len(idx) == 0:
            continue
        ref = gs.objects[k]
        if not ref.mesh or not Path(ref.mesh).is_file():
            raise InputError(f"the mesh of object '{ref.name}' is not found: {ref.mesh or '(none recorded)'}")
        mesh, _ = load_mesh(ref.mesh, ref.scale)
        height = None
        if table is not None:  # the recorded height, or (none recorded) the mesh's lowest vertex, as the judge's
            height = table.height if table.height is not None else float(mesh.vertices[:, 2].min())
        extra = {key: gs.extras[key][idx].reshape(-1) for key in ("label", "suc6", "pen_mm") if key in gs.extras}
        scenes.append(
            grasp_scene(
                mesh,
                gs.poses[idx],
                labels=extra.get("label"),
                suc6=extra.get("suc6"),
                pen_mm=extra.get("pen_mm"),
                titles=[f"grasp {int(i)}" for i in idx],
                name=ref.name,
                table=height,
                hand=gs.hand,
            )
        )
    if not scenes:
        raise InputError(f"{grasps} holds no grasps")
    return scenes


def view(
    grasps: Path = typer.Argument(..., help="canonical grasp file (.safetensors)"),
    html: Path | None = typer.Option(None, "--html", help="write a self-contained HTML view (opens offline)"),
    glb: Path | None = typer.Option(None, "--glb", help="write a GLB scene"),
    serve: bool = typer.Option(False, "--serve", help="serve the interactive viewer over HTTP"),
    host: str = typer.Option("127.0.0.1", "--host", help="address to serve on (with --serve)"),
    port: int = typer.Option(8765, "--port", min=PORTS[0], max=PORTS[1], help="port to serve on (0: any free one)"),
    open_browser: bool = typer.Option(False, "--open", help="also open the served viewer in a browser"),
    object_name: str | None = typer.Option(None, "--object", help="only this object of the file"),
    limit: int | None = typer.Option(None, "--limit", min=1, help="at most this many grasps per object"),
    layout: str = typer.Option("grid", "--layout", help="GLB: grid (one cell per grasp) or overlay"),
    title: str | None = typer.Option(None, "--title", help="page title"),
    hand: str = typer.Option(
        "shadow", "--hand", help="the hand whose grasps the file holds (it records its own): shadow, leap or allegro"
    ),
) -> None:
    from evograsp.errors import InputError
    from evograsp.paths import check_writable
    from evograsp.view import scene_html, write_glb, write_html
    from evograsp.view.glb import LAYOUTS

    if html is None and glb is None and not serve:
        raise InputError("give --html FILE, --glb FILE and/or --serve")
    if glb is not None and layout not in LAYOUTS:  # checked here: the HTML would be written before the GLB fails
        raise InputError(f"--layout must be one of {', '.join(LAYOUTS)}, got '{layout}'")
    for path, option in ((html, "--html"), (glb, "--glb")):
        if path is not None:
            check_writable(path, option)
    if serve:
        check_address(host, port)
    scenes = load_scenes(grasps, object_name, limit, hand)
    title = title or f"evograsp · {grasps.name}"
    count = sum(len(s.grasps) for s in scenes)
    if html is not None:
        write_html(scenes, html, title)
        print(f"wrote {html} ({count} grasps, {len(scenes)} object{'s' if len(scenes) > 1 else ''})")
    if glb is not None:
        write_glb(scenes, glb, layout)
        print(f"wrote {glb} ({count} grasps, {layout} layout)")
    if serve:
        from evograsp.view.server import WebServer, page_routes

        server = WebServer(page_routes(scene_html(scenes, title, mode="serve")), host, port)
        print(f"viewer at {server.url} (Ctrl-C to stop)", flush=True)
        server.serve_until_interrupted(open_browser)
