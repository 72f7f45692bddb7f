"""Preference sources behind one interface: ``source(obj, poses) -> Labels``.

* :class:`SimPreference` — the anchor rule: up to ``top_k`` (5) grasps that pass all six shake
  directions, those with the lowest penetration, are preferred; all others are not.
* :class:`RegionPreference` — a geometric wish (no hand contact within a region of the object, the
  paper's camera-lens example) on top of a base source: grasps touching the region are never preferred.
* :class:`CallablePreference` — any user function ``(obj, poses) -> labels``.
* Human labels come from the labelling store (:mod:`evograsp.store`) through :class:`StoredPreference`.

:func:`parse_preference` turns the command line's ``--preference`` into one of them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import torch

from evograsp.errors import InputError
from evograsp.hand import load_hand
from evograsp.objects import GraspObject
from evograsp.physics.terms import CONTACT_TOLERANCE

PREFERRED, NOT_PREFERRED, UNLABELLED = 1, -1, 0


@dataclass
class Labels:
    """labels (N,) int64 in {+1, −1, 0}; ``success`` (N,) bool where the source knows it;
    ``info`` per-grasp arrays / scalars (e.g. penetration) for logging; ``goal`` (N,) bool: whether a
    grasp is what the source asks for, where that is more than success (the adaptive learning rate
    follows it)."""

    labels: torch.Tensor
    success: torch.Tensor | None = None
    info: dict = field(default_factory=dict)
    goal: torch.Tensor | None = None

    @property
    def success_rate(self) -> float | None:
        return None if self.success is None else float(self.success.float().mean())

    @property
    def goal_rate(self) -> float | None:
        """Share of grasps that meet the source's goal (its success rate when it sets no goal)."""
        return self.success_rate if self.goal is None else float(self.goal.float().mean())


def top_k_preferred(
    success: torch.Tensor, penetration: torch.Tensor, k: int, rest: int = NOT_PREFERRED
) -> torch.Tensor:
    """+1 for the (at most) k successful grasps with the lowest penetration, −1 for the failures, and
    ``rest`` for the other successful grasps (the anchor: −1; 0 leaves them out of the loss)."""
    labels = torch.full(success.shape, NOT_PREFERRED, dtype=torch.long)
    idx = torch.nonzero(success).flatten()
    if len(idx):
        labels[idx] = rest
        best = idx[torch.argsort(penetration[idx], stable=True)[:k]]
        labels[best] = PREFERRED
    return labels


class SimPreference:
    """Labels from the MuJoCo shake test (the default protocol unless given)."""

    name = "sim"

    def __init__(self, top_k: int = 5, protocol=None, workers: int | None = None, rest: int = NOT_PREFERRED):
        from evograsp.sim import get_protocol

        if rest not in (NOT_PREFERRED, UNLABELLED):
            raise InputError("the successful grasps outside the top k are either not preferred (-1) or left out (0)")
        if top_k < 1:
            raise InputError(f"top_k (the most grasps preferred per batch) must be at least 1, got {top_k}")
        self.top_k = top_k
        self.rest = rest
        self.protocol = get_protocol(protocol)
        self.workers = workers

    def __call__(self, obj: GraspObject, poses: torch.Tensor) -> Labels:
        from evograsp.sim import evaluate_object

        res = evaluate_object(obj, poses, protocol=self.protocol, workers=self.workers, progress=False)
        success = torch.as_tensor(res.suc6, dtype=torch.bool)
        pen = torch.as_tensor(res.pen_mm, dtype=torch.float32)
        return Labels(
            top_k_preferred(success, pen, self.top_k, self.rest),
            success,
            {"pen_mm": pen, "suc1": torch.as_tensor(res.suc1, dtype=torch.bool)},
        )


@dataclass(frozen=True)
class Region:
    """A sphere (centre, radius) or an axis-aligned box (lo, hi) in the object frame, metres."""

    kind: str
    a: tuple[float, float, float]
    b: tuple[float, float, float] | float

    def contains(self, p: torch.Tensor) -> torch.Tensor:
        if self.kind == "sphere":
            return (p - torch.tensor(self.a, dtype=p.dtype)).norm(dim=-1) <= float(self.b)
        lo, hi = torch.tensor(self.a, dtype=p.dtype), torch.tensor(self.b, dtype=p.dtype)
        return ((p >= lo) & (p <= hi)).all(-1)

    @staticmethod
    def parse(spec: str) -> Region:
        """``sphere:x,y,z,r`` or ``box:x0,y0,z0,x1,y1,z1`` (metres, object frame)."""
        kind, _, nums = spec.partition(":")
        try:
            v = [float(x) for x in nums.split(",") if x.strip()]
        except ValueError:
            raise InputError(f"region '{spec}': numbers expected") from None
        if kind == "sphere" and len(v) == 4 and v[3] > 0:
            return Region("sphere", tuple(v[:3]), v[3])
        if kind == "box" and len(v) == 6 and all(v[i] < v[i + 3] for i in range(3)):
            return Region("box", tuple(v[:3]), tuple(v[3:]))
        raise InputError(f"region '{spec}': use sphere:x,y,z,r or box:x0,y0,z0,x1,y1,z1 (metres, object frame)")


def touches_region(
    obj: GraspObject, poses: torch.Tensor, region: Region, tol: float = CONTACT_TOLERANCE
) -> torch.Tensor:
    """(N,) whether any hand surface point within ``tol`` of (or inside) the object lies in the region."""
    hand = load_hand()
    with torch.no_grad():
        pts = hand.surface_points(poses)
        near = obj.sdf(pts) < tol
        return (near & region.contains(pts)).any(-1)


class RegionPreference:
    """No hand contact within ``region``: touching grasps are not preferred; among the others the
    base source decides (default: the shake test).

    With the shake test as the base, the base's top k of the grasps that avoid the region and pass are
    preferred and the other such grasps get ``rest`` — by default left out (0), not the base's rule:
    once most grasps avoid the region, marking the good ones beyond the top k not preferred would push
    the policy back towards the region (measured: the touching share fell, then climbed back).
    """

    name = "region"

    def __init__(self, region: Region, base=None, rest: int = UNLABELLED):
        if rest not in (NOT_PREFERRED, UNLABELLED):
            raise InputError(
                "the grasps that avoid the region outside the top k are either not preferred (-1) or left out (0)"
            )
        self.region = region
        self.base = base if base is not None else SimPreference()
        self.rest = rest

    def __call__(self, obj: GraspObject, poses: torch.Tensor) -> Labels:
        touching = touches_region(obj, poses, self.region)
        base = self.base(obj, poses)
        ok = ~touching if base.success is None else base.success & ~touching
        if isinstance(self.base, SimPreference) and base.success is not None:
            # touching grasps are outside ``ok``, so top_k_preferred already marks them not preferred
            labels = top_k_preferred(ok, base.info["pen_mm"], self.base.top_k, self.rest)
        else:
            labels = torch.where(touching, torch.full_like(base.labels, NOT_PREFERRED), base.labels)
        # the goal is holding without touching: Suc.6 alone falls as grasps leave the (often easiest)
        # region, and following it would raise the learning rate just when the policy is moving away
        return Labels(labels, base.success, {**base.info, "touching": touching}, goal=ok)


class CallablePreference:
    """Wrap ``fn(obj, poses) -> labels (N,)`` in {+1, −1, 0}."""

    name = "callable"

    def __init__(self, fn: Callable[[GraspObject, torch.Tensor], torch.Tensor]):
        self.fn = fn

    def __call__(self, obj: GraspObject, poses: torch.Tensor) -> Labels:
        labels = torch.as_tensor(self.fn(obj, poses), dtype=torch.long)
        if labels.shape != (len(poses),) or not torch.isin(labels, torch.tensor([-1, 0, 1])).all():
            raise InputError(f"a preference function must return {len(poses)} labels in {{+1, -1, 0}}")
        return Labels(labels)


#: what ``--preference`` accepts
PREFERENCE_SPECS = "sim, human or region:sphere:x,y,z,r / region:box:x0,y0,z0,x1,y1,z1"


def parse_preference(spec: str, store: str | Path | None = None, top_k: int = 5):
    """The source ``spec`` names: ``sim`` (the shake test's top ``top_k``), ``region:…`` (no contact
    within a region, then the shake test) or ``human`` (the labelled batches of the store at ``store``)."""
    if store is not None and spec != "human":
        raise InputError(f"--store (a labelling store) is read with --preference human only, not with '{spec}'")
    if spec == "sim":
        return SimPreference(top_k=top_k)
    if spec.startswith("region:"):
        return RegionPreference(Region.parse(spec[len("region:") :]), SimPreference(top_k=top_k))
    if spec == "human":
        if store is None:
            raise InputError("--preference human reads labels from a labelling store: pass --store DB")
        from evograsp.store.preference import StoredPreference

        return StoredPreference(store)
    raise InputError(f"unknown preference '{spec}' ({PREFERENCE_SPECS})")
