"""Every seed of an evolution run, from one place.

A seed is numpy's ``SeedSequence`` hash of (root, draw, round) (:func:`evograsp.seeds.stream_seed`): each
kind of draw (:class:`Draw`) and each round gets a stream of its own, so no two draws of a run, nor of two
runs with different seeds, share a seed. (The arithmetic this replaces, ``seed * 7 + r`` and the like, gave
run seed 1's round 1 the seed of run seed 0's round 8.)

The held-out sample's root is :data:`HELD_OUT_SEED`, never the run's seed: every run, whatever its
``--seed``, is judged on the same held-out grasps; with ``EvolveConfig.eval_reseed`` each round on
grasps of its own, drawn from the same root.
"""

from __future__ import annotations

from enum import IntEnum

from evograsp.seeds import stream_seed

#: the held-out sample's seed: the same for every run and (unless ``eval_reseed``) every round. Its value
#: is the one the held-out sample has always had, so the starting models' round-0 numbers stay comparable.
HELD_OUT_SEED = 1_000_003


class Draw(IntEnum):
    """What a seed is for. The values are part of every seed's hash: changing one changes results."""

    ADAPTER = 1  # LoRA A's initial weights
    PROPOSAL = 2  # a round's training sample (the trajectories that are labelled)
    DROPOUT = 3  # LoRA dropout during a round's finetuning
    PAIRING = 4  # Diffusion-DPO's random pairs of preferred and not preferred grasps
    HELD_OUT = 5  # a round's own held-out sample (eval_reseed)


def seed_for(root: int, draw: Draw, round_: int = 0) -> int:
    """The seed of ``draw`` in round ``round_`` of the run seeded ``root`` (both ≥ 0): 63 bits, so it
    fits a torch generator and a SQLite integer (the labelling store records proposal seeds)."""
    if root < 0 or round_ < 0:
        raise ValueError(f"seeds derive from non-negative roots and rounds, got {root} and {round_}")
    return stream_seed(root, int(draw), round_)


def held_out_seed(r: int, reseed: bool = False) -> int:
    """The held-out sample's seed of round r: :data:`HELD_OUT_SEED`, or with ``reseed`` one per round."""
    return seed_for(HELD_OUT_SEED, Draw.HELD_OUT, r) if reseed else HELD_OUT_SEED
