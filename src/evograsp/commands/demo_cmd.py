"""``evograsp demo``: the main job — generate, judge, evolve and report on a generated object set."""

from __future__ import annotations

from pathlib import Path

import typer

from evograsp.evolution.config import MAX_SEED


def register(app: typer.Typer) -> None:
    app.command("demo", help="Generate grasps for built-in objects, judge them in MuJoCo, evolve, and write a report.")(
        demo
    )


def demo(
    out: Path = typer.Option(Path("demo_out"), "--out", help="report folder (index.html)"),
    quick: bool = typer.Option(False, "--quick", help="a reduced run (2 objects, 8 grasps, 1 round)"),
    rounds: int | None = typer.Option(None, "--rounds", min=0, help="HPO rounds (default: 3; --quick: 1)"),
    workers: int | None = typer.Option(None, "--workers", min=1, help="simulation processes (default: cores)"),
    seed: int = typer.Option(0, "--seed", min=0, max=MAX_SEED),
    hand: str = typer.Option(
        "shadow", "--hand", help="the hand grasping: shadow, leap or allegro (its shipped models)"
    ),
) -> None:
    from dataclasses import replace

    from evograsp.demo.run import DemoConfig, run_demo
    from evograsp.hand import get_hand
    from evograsp.paths import check_writable

    hand = get_hand(hand).name  # an unknown hand: one line, before anything
    check_writable(out, "--out", folder=True)
    cfg = DemoConfig.quick() if quick else DemoConfig()
    cfg = replace(cfg, seed=seed, workers=workers, rounds=rounds if rounds is not None else cfg.rounds, hand=hand)
    index = run_demo(out, cfg)
    print(f"report: {index.resolve()}")
