"""Seeds derived from a root seed and a key: the one place a seed is made from others.

Two derivations, one for each kind of key, and both pinned, since every recorded run's grasps follow from
their values:

- :func:`stream_seed` keys by integers (what a seed is for, a round, …): numpy's ``SeedSequence`` hash,
  so no two keys of one root, nor two roots, share a seed (the evolution's seeds, ``evolution.seeds``);
- :func:`named_seed` keys by names (an object, a proposer): a SHA-256 of the root and the names, so a
  seed depends on what it is for and not on the order things are done in (the data engine's proposals).
"""

from __future__ import annotations

import hashlib

import numpy as np


def stream_seed(root: int, *key: int) -> int:
    """The seed of the integer ``key`` under ``root`` (all ≥ 0): 63 bits, so it fits a torch generator and a
    SQLite integer."""
    if root < 0 or any(k < 0 for k in key):
        raise ValueError(f"seeds derive from non-negative roots and keys, got {root} and {key}")
    state = np.random.SeedSequence(entropy=root, spawn_key=tuple(int(k) for k in key)).generate_state(1, np.uint64)
    return int(state[0]) >> 1


def named_seed(root: int, *names: str) -> int:
    """The seed of ``names`` under ``root``: 56 bits of the SHA-256 of ``"root:name:…"``."""
    h = hashlib.sha256(":".join(map(str, (root, *names))).encode()).digest()
    return int.from_bytes(h[:7], "little")
