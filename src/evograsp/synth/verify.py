"""Grasps verified in simulation (``evograsp grasp --verify``): the candidates the sampler draws are judged,
best ranked first, and the ones that held are written first.

The default pipeline keeps the ``num`` best of ``oversample × num`` draws by a geometric ranking
(:func:`~evograsp.sampling.projection.rank_key`: fingers on the surface, none too deep), which predicts
a simulator's verdict only weakly. Verification replaces the guess by the test itself: the same
``oversample × num`` candidates (the same draws as the default pipeline's, projected alike) are judged by
the protocol (the current one unless told; on the table with ``table``), and the ``num`` written are those
that held (Suc.6), best ranked first, then, if fewer held, the best ranked of the rest: a file always has
``num`` grasps, and its ``extra.suc6`` says which held. The candidates are judged in rank order, ``num``
at a time, until ``num`` have held, which writes what judging them all would (each grasp is simulated on
its own) in fewer simulations. It costs up to one simulation per candidate (``workers`` processes), so it
is an option, not the default.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from evograsp.synth.engine import VERDICTS, verdict_tensors


@dataclass
class VerifiedSample:
    """The ``num`` grasps written (best first), their trajectories (steps + 1, num, D), their verdicts
    (``VERDICTS`` as tensors) and what the verification found (``info``)."""

    poses: torch.Tensor
    trajectory: torch.Tensor
    verdicts: dict[str, torch.Tensor]
    timesteps: list[int]
    sample_seconds: float
    info: dict = field(default_factory=dict)


def verified_sample(
    model,
    obj,
    num: int,
    config=None,
    *,
    seed: int = 0,
    protocol: str | None = None,
    table=None,
    height: float | None = None,
    workers: int | None = None,
    critic=None,
) -> VerifiedSample:
    """``num`` grasps of ``obj`` from ``model`` sampled with ``config`` (a
    :class:`~evograsp.sampling.defaults.SamplingConfig`, default the sampling defaults), its
    ``config.oversample × num`` candidates judged by ``protocol`` (module doc). ``table``: a
    :class:`~evograsp.data.table.Table` under the object, its resolved ``height`` (m): the candidates are
    then drawn above it, ranked with it and judged on it (the protocol's tabletop variant)."""
    from evograsp.bounds import check_draws
    from evograsp.models.critic import object_centre
    from evograsp.objects.sdf import SDFBank
    from evograsp.sampling import GraspSampler
    from evograsp.sampling.defaults import sampling_defaults
    from evograsp.sim import evaluate_object

    config = config or sampling_defaults(model.config.hand)
    k = config.oversample
    check_draws(num, k)
    start = time.perf_counter()
    # the default pipeline's own draws (oversample × num from one generator, projected alike), all kept
    sampler = GraspSampler(model, config.replace(oversample=1), critic=critic)
    res = sampler.sample(obj, num * k, seed=seed, table=None if height is None else [height])
    poses = res.poses
    collision = SDFBank([obj.collision_sdf]).bind(torch.zeros(len(poses), dtype=torch.long))
    heights = None if height is None else torch.full((len(poses),), float(height))
    centres = object_centre(obj).expand(len(poses), 3)
    key = sampler.ranking(poses, collision, heights, centres)  # the default pipeline's own ranking
    # judged in rank order, a batch of num at a time, until num have held: the held ones first by rank
    # are then the same as if every candidate had been judged (each grasp is simulated on its own)
    rank = torch.from_numpy(np.argsort(key.numpy(), kind="stable"))
    found: list[dict[str, torch.Tensor]] = []
    done, n_held, sim_seconds, version = 0, 0, 0.0, None
    while done < len(rank) and n_held < num:
        batch = rank[done : done + num]
        r = evaluate_object(
            obj, poses[batch], protocol=protocol, workers=workers, progress=False, hand=sampler.description, table=table
        )
        found.append(verdict_tensors(r))
        done, n_held = done + len(batch), n_held + int(found[-1]["suc6"].sum())
        sim_seconds, version = sim_seconds + float(r.sim_seconds), r.protocol.version
    judged = rank[:done]
    verdicts = {v: torch.cat([f[v] for f in found]) for v in VERDICTS}
    held = verdicts["suc6"]
    # held first, each part in rank order (argsort is stable: the judged ones are already ranked)
    pick = torch.from_numpy(np.argsort(~held.numpy(), kind="stable")[:num])
    order = judged[pick]
    verdicts = {v: a[pick] for v, a in verdicts.items()}
    info = {
        "protocol": version,
        "candidates": len(poses),
        "judged": done,
        "held": n_held,
        "written_held": int(held[pick].sum()),
        "sim_cpu_seconds": sim_seconds,
        "ranking": sampler.ranking_name,
        "seconds": time.perf_counter() - start,
    }
    trajectory = res.trajectory[:, order]
    return VerifiedSample(poses[order], trajectory, verdicts, res.timesteps, res.seconds, info)
