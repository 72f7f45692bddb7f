"""``evograsp info``: versions, a hand (``--hand``, default the canonical ShadowHand), the data roots found."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    app.command("info", help="Print versions, a hand (--hand; the canonical one by default) and the data roots found.")(
        info
    )


def _sources() -> dict:
    """Where a hand's MJCF comes from, for the hands not shipped as a Menagerie model."""
    from evograsp.hand.assets import asset_root
    from evograsp.hand.registry import DEFAULT_HAND

    return {DEFAULT_HAND: lambda: f"OpenAI ShadowHand MJCF from {asset_root() / 'hand'}"}


def info(
    hand: str = typer.Option("shadow", "--hand", help="the hand to describe: shadow, leap or allegro"),
) -> None:
    import platform

    import mujoco
    import torch

    import evograsp
    from evograsp.data.dexgraspbench import DGB_HANDS
    from evograsp.hand import load_hand
    from evograsp.hand.registry import HAND_NAMES, MENAGERIE, get_hand
    from evograsp.paths import cache_dir, data_roots
    from evograsp.sampling.defaults import sampling_defaults

    desc = get_hand(hand)  # an unknown --hand is refused in one line
    model = load_hand(hand=desc.name)
    print(
        f"evograsp {evograsp.__version__}  python {platform.python_version()}  "
        f"torch {torch.__version__}  mujoco {mujoco.__version__}"
    )
    source = _sources().get(desc.name, lambda: f"MuJoCo Menagerie model shipped in {MENAGERIE}")()
    print(f"hand: {desc.name}: {source} (hands: {', '.join(HAND_NAMES)}; --hand)")
    wrist = f" ({desc.wrist_joints} of them a wrist)" if desc.wrist_joints else ""
    print(
        f"  {model.num_joints} joints{wrist}, {len(model.body_names)} bodies, root {model.body_names[0]}, "
        f"poses of {model.pose_dim} numbers"
    )
    print(
        f"  {len(model.surface)} surface points, {len(model.contacts)} contact candidates, "
        f"{len(model.keypoints)} keypoints ({len(model.keypoint_pairs)} SRF pairs)"
    )
    if desc.name in DGB_HANDS:
        print(f"  DexGraspBench: hand={DGB_HANDS[desc.name].config} ({DGB_HANDS[desc.name].xml})")
    print(f"  grasp defaults: {sampling_defaults(desc).label()}")
    print(f"cache: {cache_dir()}")
    roots = data_roots()
    if not roots:
        print("data roots: none found (set EVOGRASP_DATA or pass --root)")
    for r in roots:
        found = [n for n in ("MultiDex_UR", "dexgraspnet_sample") if (r / n).exists()]
        print(f"data root: {r}" + (f"  ({', '.join(found)})" if found else ""))
