"""``evograsp label``: the labelling web app (look, mark preferred / not preferred, Evolve)."""

from __future__ import annotations

from pathlib import Path

import typer

from evograsp.commands.serving import PORTS, check_address
from evograsp.evolution.config import EvolveConfig

_D = EvolveConfig()  # the option defaults are the settings' own


def register(app: typer.Typer) -> None:
    app.command("label", help="Label sampled grasps in the browser and evolve the model on the labels (HPO).")(label)


def build_session(
    mesh: Path | None,
    store: Path | None,
    out: Path | None,
    model: Path | None,
    num: int,
    steps: int,
    scale: float,
    seed: int,
    guided: bool,
    beta: float,
    lr: float,
    n_ft: int,
    sim: bool,
    table: bool = _D.table,
    table_height: float | None = _D.table_height,
    hand: str | None = None,
):
    """The :class:`LabelSession` the options describe (a new run with --mesh, or the store's latest).

    ``hand``: whose grasps to label (None: ``model``'s, else the store's, else the default hand); without
    ``model``, the store's model (carrying on) or the hand's shipped one. A model of another hand than
    ``hand`` is refused before anything is written."""
    from evograsp.app import LabelSession
    from evograsp.errors import InputError
    from evograsp.evolution.hands import check_hand, hand_model
    from evograsp.hand import get_hand
    from evograsp.objects import load_object
    from evograsp.paths import check_writable
    from evograsp.store import Store

    if mesh is None and store is None:
        raise InputError("give --mesh FILE (a new labelling run) or --store DB (carry on with its latest batch)")
    if num < 2:
        raise InputError("--num must be at least 2")
    # the settings first: a bad one is refused before the store is created
    cfg = EvolveConfig(
        rounds=1,
        steps=steps,
        num=num,
        beta=beta,
        n_ft=n_ft,
        lr=lr,
        guided=guided,
        seed=seed,
        table=table,
        table_height=table_height,
    )
    desc = None if hand is None else get_hand(hand)  # an unknown hand: one line, before anything
    if model is not None:  # and the model: a foreign folder, or another hand's, is refused before the store is created
        from evograsp.models import GraspModel

        GraspModel.from_pretrained(model)
        if desc is not None:
            check_hand(model, desc)
    if mesh is None:
        db = Store(store, create=False)
        batches = db.batches()
        if not batches:
            raise InputError(f"{store} holds no batch yet: start with --mesh FILE --store {store}")
        latest = batches[-1]
        obj = db.load_object(latest.object_id)
        if out is None:
            if latest.run_dir is None:
                raise InputError("give --out DIR, the evolve run folder")
            out = Path(latest.run_dir)
        base = model or Path(latest.model_path)  # the store's model, whose hand its batches are
        if desc is not None and model is None:
            check_hand(base, desc, "the store's model")
    else:
        obj = load_object(mesh, scale)
        out = out or Path("labelling") / obj.name
        path = Path(store or out / "labels.sqlite")
        check_writable(out, "--out", folder=True)
        check_writable(path, "--store")
        held = Store(path, create=False).hand if path.is_file() else None  # an existing store's hand
        # the model given, else the hand's shipped one (the store's hand unless --hand says)
        base = model or hand_model(None, desc or (get_hand(held) if held else get_hand()))
        db = Store(path)
    return LabelSession(db, obj, base, cfg, out, sim=sim)


def label(
    mesh: Path | None = typer.Option(None, "--mesh", help="object mesh to label grasps of (a new run)"),
    store: Path | None = typer.Option(None, "--store", help="labelling store (default with --mesh: OUT/labels.sqlite)"),
    host: str = typer.Option("127.0.0.1", "--host", help="address to serve on (0.0.0.0: every interface)"),
    port: int = typer.Option(8765, "--port", min=PORTS[0], max=PORTS[1], help="port (0: any free one)"),
    out: Path | None = typer.Option(None, "--out", help="evolve run folder (default: labelling/<object>)"),
    model: Path | None = typer.Option(
        None, "--model", help="consistency model folder (default: the --hand's shipped one; must be that hand's)"
    ),
    hand: str | None = typer.Option(
        None,
        "--hand",
        help="whose grasps to label: shadow, leap or allegro (default: the --model's, else the --store's, else "
        "shadow); --model must be that hand's",
        show_default=False,
    ),
    num: int = typer.Option(16, "--num", help="grasps per batch"),
    steps: int = typer.Option(_D.steps, "--steps", help="K sampling steps (≥ 2)"),
    scale: float = typer.Option(1.0, "--scale", help="mesh scale (with --mesh)"),
    seed: int = typer.Option(_D.seed, "--seed"),
    no_guidance: bool = typer.Option(False, "--no-guidance"),
    beta: float = typer.Option(_D.beta, "--beta"),
    lr: float = typer.Option(_D.lr, "--lr"),
    n_ft: int = typer.Option(_D.n_ft, "--n-ft", help="finetuning passes per round"),
    sim: bool = typer.Option(False, "--sim", help="show the shake test's verdict on every grasp (slower batches)"),
    table: bool = typer.Option(
        _D.table,
        "--table",
        help="a table under the object (normal +z): batches are sampled above it and drawn on it, --sim judges "
        "them on it (v3-table)",
    ),
    table_height: float | None = typer.Option(
        _D.table_height,
        "--table-height",
        help="with --table: its height in the object frame, m (default: the mesh's lowest vertex)",
        show_default=False,
    ),
    open_browser: bool = typer.Option(False, "--open", help="also open the app in a browser"),
) -> None:
    from evograsp.app import label_server

    check_address(host, port)  # before the session writes its store and first batch
    session = build_session(
        mesh,
        store,
        out,
        model,
        num,
        steps,
        scale,
        seed,
        not no_guidance,
        beta,
        lr,
        n_ft,
        sim,
        table,
        table_height,
        hand,
    )
    server = label_server(session, host, port, quiet=True)
    print(
        f"labelling {session.obj.name} ({session.hand} hand): batch {session.batch_id}"
        f" (round {session.store.batch(session.batch_id).round}),"
        f" store {session.store.path}, run {session.run_dir}"
    )
    print(f"open {server.url} (Ctrl-C to stop)", flush=True)
    server.serve_until_interrupted(open_browser)
