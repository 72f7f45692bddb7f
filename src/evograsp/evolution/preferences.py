"""Preference sources behind one interface: ``source(obj, poses) -> Labels``.

* :class:`SimPreference` — the shake test: the ``graded`` rule (the default: the grasps that pass all six
  directions ranked by a graded score of v2's measurements) or the anchor's ``top-k`` rule (up to
  ``top_k`` passing grasps of lowest penetration preferred, all others not).
* :class:`RegionPreference` — a geometric wish (no hand contact within a region of the object, the
  paper's camera-lens example) on top of a base source: grasps touching the region are never preferred.
* :class:`CallablePreference` — any user function ``(obj, poses) -> labels``.
* Human labels come from the labelling store (:mod:`evograsp.store`) through
  :class:`~evograsp.evolution.human.StoredPreference`.

:func:`parse_preference` turns the command line's ``--preference`` into one of them.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from evograsp.errors import InputError
from evograsp.evolution.config import LABEL_RULES
from evograsp.evolution.hands import bind_hand, bound
from evograsp.evolution.labels import NOT_PREFERRED, PREFERRED, UNLABELLED, Labels
from evograsp.hand import DEFAULT_HAND, HandDescription, HandModel, get_hand, load_hand
from evograsp.objects import GraspObject
from evograsp.physics.terms import CONTACT_TOLERANCE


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


#: the score of a grasp the judge refuses (inadmissible, invalid, unstable): below every other score
WORST_SCORE = -1.0
#: weight of the graded score's drift penalties (each term within [0, 1] before its weight); the depth
#: penalty's is a setting, ``EvolveConfig.depth_weight``
DRIFT_WEIGHT = 0.25


def checked_depth_weight(depth_weight: float | None) -> float:
    """The graded score's depth weight: ``EvolveConfig.depth_weight`` for None, refused below 0."""
    from evograsp.evolution.config import EvolveConfig

    depth_weight = EvolveConfig.depth_weight if depth_weight is None else depth_weight
    if not depth_weight >= 0:
        raise InputError(f"depth_weight must be 0 or more (depth is never rewarded), got {depth_weight}")
    return depth_weight


def graded_scores(res, protocol=None, depth_weight: float | None = None) -> np.ndarray:
    """(N,) a graded score of each judged grasp (an :class:`~evograsp.sim.evaluate.ObjectResult`) within
    [−1, 1], from what protocol v2 measures, not only pass/fail.

    Per push direction: 0 if it failed, else 1 − displacement / the limit, times 1 − rotation / the limit
    (when the protocol tests rotation) — a grasp that holds the object still scores higher than one that
    barely holds. Their mean over the six directions, minus ``DRIFT_WEIGHT`` × each of the squeeze's and the
    approach's drift (as a share of the squeeze-drift limit, at most 1) and ``depth_weight`` (default:
    ``EvolveConfig.depth_weight``) × the depth as a share of the admissible bound. Depth only ever lowers
    the score: a grasp pressed deeper is never ranked above the same grasp less deep. Inadmissible,
    invalid or unstable grasps score :data:`WORST_SCORE`, below any grasp the judge accepts.
    """
    from evograsp.sim import get_protocol

    depth_weight = checked_depth_weight(depth_weight)
    p = get_protocol(protocol if protocol is not None else res.protocol)
    held = np.asarray(res.directions, dtype=bool)
    disp = np.nan_to_num(np.asarray(res.displacement_mm, dtype=np.float64), nan=np.inf)
    q = np.clip(1.0 - disp / (p.max_displacement * 1000.0), 0.0, 1.0)
    if p.max_rotation:
        rot = np.nan_to_num(np.asarray(res.rotation_deg, dtype=np.float64), nan=np.inf)
        q = q * np.clip(1.0 - rot / np.degrees(p.max_rotation), 0.0, 1.0)
    hold = (q * held).mean(1)
    drift_lim = (p.max_squeeze_drift or p.max_displacement) * 1000.0

    def share(x) -> np.ndarray:
        x = np.nan_to_num(np.asarray(x, dtype=np.float64), nan=drift_lim)
        return np.clip(np.abs(x) / drift_lim, 0.0, 1.0)

    pen = np.asarray(res.pen_mm, dtype=np.float64)
    pen_lim = (p.max_penetration or 0.005) * 1000.0
    depth = np.clip(np.nan_to_num(pen, nan=pen_lim) / pen_lim, 0.0, 1.0)
    score = hold - DRIFT_WEIGHT * (share(res.squeeze_drift_mm) + share(res.approach_drift_mm)) - depth_weight * depth
    refused = ~np.asarray(res.admissible, dtype=bool) | ~np.asarray(res.valid, dtype=bool)
    refused |= np.asarray(res.unstable, dtype=bool) | np.isnan(pen)
    return np.where(refused, WORST_SCORE, np.maximum(score, WORST_SCORE + 1e-3))


def graded_preferred(
    success: torch.Tensor, score: torch.Tensor, k: int, bottom: float = 0.5, rest: int = UNLABELLED
) -> torch.Tensor:
    """Labels from graded scores: +1 for the (at most) k successful grasps with the highest score; −1
    for every grasp that failed and for the successful ones in the batch's lowest ``bottom`` share of
    scores; ``rest`` (default: left out) for the successful grasps between. Ties keep sample order."""
    labels = torch.full(success.shape, NOT_PREFERRED, dtype=torch.long)
    idx = torch.nonzero(success).flatten()
    if len(idx):
        labels[idx] = rest
        cut = torch.quantile(score.double(), bottom) if 0 < bottom < 1 else None
        if cut is not None:
            labels[idx[score[idx].double() <= cut]] = NOT_PREFERRED
        best = idx[torch.argsort(-score[idx], stable=True)[:k]]
        labels[best] = PREFERRED
    return labels


class SimPreference:
    """Labels from the MuJoCo shake test (the default protocol unless given).

    ``top_k`` and ``rule`` default to :class:`~evograsp.evolution.config.EvolveConfig`'s (graded, 8).
    ``rule="top-k"`` (the anchor): the ≤ k successful grasps with the lowest penetration are preferred,
    the rest not (``rest``). ``rule="graded"``: the successful grasps are ranked by
    :func:`graded_scores` (how still they hold the object, the drifts, then depth — never rewarded),
    the ≤ k best are preferred, failures and the batch's lower half of scores are not, the others are
    left out (:func:`graded_preferred`). Either way ``info["score"]`` carries the graded score.

    ``hand``: whose grasps it judges (a registry name). None: the model's, bound by the
    :class:`~evograsp.evolution.evolve.Evolver` that asks it (:meth:`for_hand`); used alone, the default hand.
    """

    name = "sim"

    def __init__(
        self,
        top_k: int | None = None,
        protocol=None,
        workers: int | None = None,
        rest: int = NOT_PREFERRED,
        rule: str | None = None,
        depth_weight: float | None = None,
        table=None,
        hand: str | HandDescription | None = None,
    ):
        from evograsp.evolution.config import EvolveConfig
        from evograsp.sim import get_protocol, tabletop_protocol

        # the rule and k default to the evolution's settings, so every caller labels the same way
        top_k = EvolveConfig.top_k if top_k is None else top_k
        rule = EvolveConfig.labels if rule is None else rule

        if rest not in (NOT_PREFERRED, UNLABELLED):
            raise InputError("the successful grasps outside the top k are either not preferred (-1) or left out (0)")
        if top_k < 1:
            raise InputError(f"top_k (the most grasps preferred per batch) must be at least 1, got {top_k}")
        if rule not in LABEL_RULES:
            raise InputError(f"label rule must be one of {', '.join(LABEL_RULES)}, got {rule!r}")
        self.top_k = top_k
        self.rest = rest
        self.rule = rule
        self.depth_weight = checked_depth_weight(depth_weight)
        # on a table (a :class:`~evograsp.data.table.Table`): the protocol's tabletop variant (v3 → v3-table)
        self.table = table
        self.protocol = get_protocol(protocol) if table is None else tabletop_protocol(protocol)
        self.workers = workers
        self.hand = None if hand is None else get_hand(hand).name

    def for_hand(self, hand: str | HandDescription) -> SimPreference:
        """This source judging ``hand``'s grasps (refused if it was made for another hand's)."""
        return bound(self, hand, "the shake-test preference")

    def __call__(self, obj: GraspObject, poses: torch.Tensor) -> Labels:
        from evograsp.sim import evaluate_object

        res = evaluate_object(
            obj,
            poses,
            protocol=self.protocol,
            workers=self.workers,
            progress=False,
            table=self.table,
            hand=self.hand or DEFAULT_HAND,
        )
        return self.labels_of(res)

    def labels_of(self, res) -> Labels:
        """The labels of a judged batch (an :class:`~evograsp.sim.evaluate.ObjectResult`)."""
        success = torch.as_tensor(res.suc6, dtype=torch.bool)
        pen = torch.as_tensor(res.pen_mm, dtype=torch.float32)
        score = torch.as_tensor(graded_scores(res, self.protocol, self.depth_weight), dtype=torch.float32)
        if self.rule == "graded":
            labels = graded_preferred(success, score, self.top_k)
        else:
            labels = top_k_preferred(success, pen, self.top_k, self.rest)
        return Labels(
            labels, success, {"pen_mm": pen, "suc1": torch.as_tensor(res.suc1, dtype=torch.bool), "score": score}
        )


@dataclass(frozen=True)
class Region:
    """A sphere (``centre``, ``radius``) or an axis-aligned box (corners ``lo``, ``hi``) in the object frame,
    metres: :meth:`sphere` and :meth:`box` make them."""

    kind: str
    centre: tuple[float, float, float] | None = None
    radius: float | None = None
    lo: tuple[float, float, float] | None = None
    hi: tuple[float, float, float] | None = None

    def __post_init__(self):
        sphere = self.centre is not None and self.radius is not None and self.lo is None and self.hi is None
        box = self.lo is not None and self.hi is not None and self.centre is None and self.radius is None
        if not ((self.kind == "sphere" and sphere) or (self.kind == "box" and box)):
            raise InputError("a region is a sphere (centre, radius) or a box (lo, hi)")

    @staticmethod
    def sphere(centre, radius: float) -> Region:
        return Region("sphere", centre=tuple(float(x) for x in centre), radius=float(radius))

    @staticmethod
    def box(lo, hi) -> Region:
        return Region("box", lo=tuple(float(x) for x in lo), hi=tuple(float(x) for x in hi))

    def contains(self, p: torch.Tensor) -> torch.Tensor:
        if self.kind == "sphere":
            return (p - torch.tensor(self.centre, dtype=p.dtype)).norm(dim=-1) <= float(self.radius)
        lo, hi = torch.tensor(self.lo, dtype=p.dtype), torch.tensor(self.hi, dtype=p.dtype)
        return ((p >= lo) & (p <= hi)).all(-1)

    @staticmethod
    def parse(spec: str) -> Region:
        """``sphere:x,y,z,r`` or ``box:x0,y0,z0,x1,y1,z1`` (metres, object frame)."""
        kind, _, nums = spec.partition(":")
        try:
            v = [float(x) for x in nums.split(",") if x.strip()]
        except ValueError:
            raise InputError(f"region '{spec}': numbers expected") from None
        if not all(math.isfinite(x) for x in v):
            raise InputError(f"region '{spec}': every coordinate and the radius must be finite numbers (metres)")
        if kind == "sphere" and len(v) == 4 and v[3] > 0:
            return Region.sphere(v[:3], v[3])
        if kind == "box" and len(v) == 6 and all(v[i] < v[i + 3] for i in range(3)):
            return Region.box(v[:3], v[3:])
        raise InputError(f"region '{spec}': use sphere:x,y,z,r or box:x0,y0,z0,x1,y1,z1 (metres, object frame)")


def touches_region(
    obj: GraspObject,
    poses: torch.Tensor,
    region: Region,
    tol: float = CONTACT_TOLERANCE,
    hand: str | HandDescription | HandModel = DEFAULT_HAND,
) -> torch.Tensor:
    """(N,) whether any surface point of ``hand`` (the poses' hand: a name, a description or a loaded
    :class:`~evograsp.hand.HandModel`) within ``tol`` of (or inside) the object lies in the region."""
    if not isinstance(hand, HandModel):
        hand = load_hand(hand=hand)
    if poses.ndim != 2 or poses.shape[-1] != hand.pose_dim:
        raise InputError(f"{hand.name} hand poses have {hand.pose_dim} numbers, got shape {tuple(poses.shape)}")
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

    ``hand``: whose grasps it judges, as :class:`SimPreference`'s (None: the model's, bound by the
    Evolver with the base's; used alone, the default hand).
    """

    name = "region"

    def __init__(self, region: Region, base=None, rest: int = UNLABELLED, hand: str | HandDescription | None = None):
        if rest not in (NOT_PREFERRED, UNLABELLED):
            raise InputError(
                "the grasps that avoid the region outside the top k are either not preferred (-1) or left out (0)"
            )
        self.region = region
        self.base = base if base is not None else SimPreference(hand=hand)
        self.rest = rest
        self.hand = None if hand is None else get_hand(hand).name

    def for_hand(self, hand: str | HandDescription) -> RegionPreference:
        """This source and its base judging ``hand``'s grasps (refused if made for another hand's)."""
        out = bound(self, hand, "the region preference")  # a copy unless it was this hand's already
        base = bind_hand(self.base, hand)
        if base is not self.base:
            out = copy.copy(out) if out is self else out
            out.base = base
        return out

    def __call__(self, obj: GraspObject, poses: torch.Tensor) -> Labels:
        touching = touches_region(obj, poses, self.region, hand=self.hand or DEFAULT_HAND)
        base = self.base(obj, poses)
        ok = ~touching if base.success is None else base.success & ~touching
        if isinstance(self.base, SimPreference) and base.success is not None:
            # touching grasps are outside ``ok``, so either rule already marks them not preferred
            if self.base.rule == "graded" and "score" in base.info:
                labels = graded_preferred(ok, base.info["score"], self.base.top_k, bottom=0.0, rest=self.rest)
            else:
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


def parse_preference(
    spec: str,
    store: str | Path | None = None,
    top_k: int | None = None,
    rule: str | None = None,
    depth_weight: float | None = None,
    table=None,
):
    """The source ``spec`` names: ``sim`` (the shake test's top ``top_k``), ``region:…`` (no contact
    within a region, then the shake test) or ``human`` (the labelled batches of the store at ``store``).
    ``table`` (a :class:`~evograsp.data.table.Table`): the shake test runs on it (its tabletop protocol).
    Whose grasps it judges is the model's: the :class:`~evograsp.evolution.evolve.Evolver` binds it."""
    if store is not None and spec != "human":
        raise InputError(f"--store (a labelling store) is read with --preference human only, not with '{spec}'")
    if spec == "sim":
        return SimPreference(top_k=top_k, rule=rule, depth_weight=depth_weight, table=table)
    if spec.startswith("region:"):
        sim = SimPreference(top_k=top_k, rule=rule, depth_weight=depth_weight, table=table)
        return RegionPreference(Region.parse(spec[len("region:") :]), sim)
    if spec == "human":
        if store is None:
            raise InputError("--preference human reads labels from a labelling store: pass --store DB")
        from evograsp.evolution.human import StoredPreference

        return StoredPreference(store)
    raise InputError(f"unknown preference '{spec}' ({PREFERENCE_SPECS})")
