"""``evograsp info``: versions, the hand, the data roots found."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    app.command("info", help="Print versions, the canonical hand and the data roots found.")(info)


def info() -> None:
    import platform

    import mujoco
    import torch

    import evograsp
    from evograsp.hand import load_hand
    from evograsp.hand.assets import asset_root
    from evograsp.paths import cache_dir, data_roots

    hand = load_hand()
    print(
        f"evograsp {evograsp.__version__}  python {platform.python_version()}  "
        f"torch {torch.__version__}  mujoco {mujoco.__version__}"
    )
    print(f"hand: OpenAI ShadowHand MJCF from {asset_root() / 'hand'}")
    print(f"  {len(hand.joint_names)} joints, {len(hand.body_names)} bodies, root {hand.body_names[0]}")
    print(
        f"  {len(hand.surface)} surface points, {len(hand.contacts)} contact candidates, "
        f"{len(hand.keypoints)} keypoints ({len(hand.keypoint_pairs)} SRF pairs)"
    )
    print(f"cache: {cache_dir()}")
    roots = data_roots()
    if not roots:
        print("data roots: none found (set EVOGRASP_DATA or pass --root)")
    for r in roots:
        found = [n for n in ("MultiDex_UR", "dexgraspnet_sample") if (r / n).exists()]
        print(f"data root: {r}" + (f"  ({', '.join(found)})" if found else ""))
