"""Training the grasp critic (:mod:`evograsp.models.critic`) on grasps judged in simulation.

The data are grasp files whose every grasp carries the judge's verdict (``suc6``): the shards of a
``data relabel`` or ``data synth`` run folder (``<run>/objects/*.safetensors``, failures included), or any
grasp file judged grasp by grasp. A file of kept grasps only (a run's ``grasps.safetensors``) teaches
nothing, since every label is a pass; it is refused. To rank the default pipeline's candidates, train on
that pipeline's candidates: ``evograsp grasp --oversample 1 --num 96`` on training objects, judged by
``evograsp data relabel --protocol P``.

``train_critic`` writes a critic folder (``config.json``, ``model.safetensors``, ``MODEL_CARD.md``,
``train_summary.json``). With ``folds`` k > 1 it first measures the critic on objects it did not see (k
folds over the objects, each trained on the others): the within-object AUC (how well it orders one object's
grasps, which is all a ranking asks of it) and the success of the 32 it ranks first of each object's
grasps against the geometric ranking's and the best possible 32.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from evograsp.console import progress
from evograsp.data.format import GraspSet, check_hand
from evograsp.errors import InputError
from evograsp.hand.model import load_hand
from evograsp.jsonio import write_json
from evograsp.models.critic import CriticConfig, GraspCritic, critic_features, feature_count, object_centre
from evograsp.objects import load_object
from evograsp.objects.sdf import SDFBank
from evograsp.paths import atomic_write_text
from evograsp.sampling.projection import DEEP_RANK, rank_key

#: grasps a ranking keeps of each object's candidates in the measurement (the default pipeline's 32 of 96)
KEEP = 32


@dataclass(frozen=True)
class CriticData:
    """Features (N, F), labels (N,), object ids (N,), the geometric rank key (N,) and the object names."""

    x: torch.Tensor
    y: torch.Tensor
    group: torch.Tensor
    rank: torch.Tensor
    names: list[str]
    protocol: str


def labelled_files(paths: list[str | Path]) -> list[Path]:
    """Grasp files from ``paths``: files as given, run folders as their ``objects/*.safetensors`` shards."""
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            shards = sorted((p / "objects").glob("*.safetensors"))
            if not shards:
                raise InputError(f"{p}: a folder without objects/*.safetensors (a data relabel or synth run folder?)")
            files += shards
        elif p.is_file():
            files.append(p)
        else:
            raise InputError(f"no such grasp file or run folder: {p}")
    return files


def critic_data(paths: list[str | Path], hand: str = "shadow", show_progress: bool = True) -> CriticData:
    """Every grasp of ``paths`` (:func:`labelled_files`) as critic features and its Suc.6 label."""
    files = labelled_files(paths)
    model = load_hand(hand=hand)
    sets = []
    for f in files:  # every file checked before the (slow) features
        gs = check_hand(GraspSet.load(f), hand, f)
        if "suc6" not in gs.extras:
            raise InputError(f"{f}: no per-grasp verdicts ('suc6'): judge it first (evograsp data relabel)")
        sets.append((f, gs))
    protocols = {str(gs.info.get("protocol", "")) for _, gs in sets}
    if len(protocols) != 1 or "" in protocols:
        raise InputError(f"the labelled files must be judged by one protocol, found {sorted(protocols)}")
    xs, ys, gs_, ranks, names = [], [], [], [], []
    for f, gs in sets if not show_progress else progress(sets, desc="critic features", unit="file"):
        for k, ref in enumerate(gs.objects):
            idx = gs.indices_of(k)
            if not len(idx):
                continue
            obj = load_object(ref.mesh, ref.scale, name=ref.name)
            poses = gs.poses[idx].float()
            bound = SDFBank([obj.collision_sdf]).bind(torch.zeros(len(idx), dtype=torch.long))
            centres = object_centre(obj).expand(len(idx), 3)
            xs.append(critic_features(model, poses, bound, centres))
            ys.append(gs.extras["suc6"][idx].float())
            ranks.append(rank_key(model, poses, bound))
            gs_.append(torch.full((len(idx),), len(names), dtype=torch.long))
            names.append(f"{f.name}:{ref.name}")
    y = torch.cat(ys)
    if bool((y > 0.5).all()) or bool((y < 0.5).all()):
        raise InputError("every labelled grasp has the same verdict: the critic needs passes and failures")
    return CriticData(torch.cat(xs), y, torch.cat(gs_), torch.cat(ranks), names, protocols.pop())


def fit_critic(
    x: torch.Tensor,
    y: torch.Tensor,
    config: CriticConfig,
    epochs: int = 30,
    lr: float = 1e-3,
    weight_decay: float = 1e-3,
    batch: int = 256,
    seed: int = 0,
) -> GraspCritic:
    """A critic fitted to (x, y) by binary cross-entropy (AdamW), each member from its own seed (its
    initial weights and batch order: ``seed`` + its index); the same seed gives the same weights."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        critic = GraspCritic(config)
        critic.mean.copy_(x.mean(0))
        critic.std.copy_(x.std(0).clamp_min(1e-3))
        for i, member in enumerate(critic.members):
            torch.manual_seed(seed + i)
            for layer in member:
                if isinstance(layer, nn.Linear):
                    layer.reset_parameters()
            gen = torch.Generator().manual_seed(seed + i)
            opt = torch.optim.AdamW(member.parameters(), lr=lr, weight_decay=weight_decay)
            critic.train()
            for _ in range(epochs):
                perm = torch.randperm(len(x), generator=gen)
                for j in range(0, len(x), batch):
                    b = perm[j : j + batch]
                    loss = nn.functional.binary_cross_entropy_with_logits(critic(x[b], member=i), y[b])
                    opt.zero_grad()
                    loss.backward()
                    opt.step()
    return critic.eval()


def _auc(score: torch.Tensor, y: torch.Tensor) -> float | None:
    pos, neg = score[y > 0.5], score[y < 0.5]
    if not len(pos) or not len(neg):
        return None
    return float((pos[:, None] > neg[None]).float().mean() + 0.5 * (pos[:, None] == neg[None]).float().mean())


def _top(key: torch.Tensor, y: torch.Tensor, group: torch.Tensor, keep: int = KEEP) -> float:
    """Mean over objects of the success of the ``keep`` least keys of each object."""
    out = [float(y[m][torch.argsort(key[m], stable=True)[:keep]].mean()) for m in (group == g for g in group.unique())]
    return sum(out) / len(out)


def ranking_quality(logit: torch.Tensor, data: CriticData, keep: int = KEEP) -> dict:
    """How the critic's ranking (deep grasps last, as the geometric key has them, then the logit) compares
    with the geometric key, the order drawn and the best possible, per object's ``keep`` first."""
    deep = (data.rank >= DEEP_RANK).float() * DEEP_RANK
    aucs = [_auc(logit[m], data.y[m]) for m in (data.group == g for g in data.group.unique())]
    aucs = [a for a in aucs if a is not None]
    return {
        "objects": int(data.group.unique().numel()),
        "grasps": len(data.y),
        "success_rate": float(data.y.mean()),
        "within_object_auc": sum(aucs) / len(aucs) if aucs else None,
        f"top{keep}_critic": _top(deep - logit, data.y, data.group, keep),
        f"top{keep}_contact_gap": _top(data.rank, data.y, data.group, keep),
        f"top{keep}_drawn_order": _top(torch.arange(len(data.y), dtype=torch.float), data.y, data.group, keep),
        f"top{keep}_best_possible": _top(-data.y, data.y, data.group, keep),
    }


def cross_validate(data: CriticData, config: CriticConfig, folds: int, seed: int = 0, **fit) -> dict:
    """:func:`ranking_quality` of critics each trained without one of ``folds`` groups of objects."""
    objs = data.group.unique()
    objs = objs[torch.randperm(len(objs), generator=torch.Generator().manual_seed(seed))]
    logit = torch.zeros(len(data.y))
    for f in range(folds):
        held = torch.isin(data.group, objs[f::folds])
        critic = fit_critic(data.x[~held], data.y[~held], config, seed=seed, **fit)
        with torch.no_grad():
            logit[held] = critic(data.x[held])
    return {"folds": folds, **ranking_quality(logit, data)}


def train_critic(
    paths: list[str | Path],
    out: str | Path,
    hand: str = "shadow",
    epochs: int = 30,
    lr: float = 1e-3,
    weight_decay: float = 1e-3,
    width: int = 256,
    dropout: float = 0.2,
    members: int = 4,
    folds: int = 0,
    seed: int = 0,
    command: str = "",
    notes: str = "",
    show_progress: bool = True,
) -> dict:
    """Train a critic on the judged grasps of ``paths`` into the folder ``out`` (module docstring);
    → the training summary (also ``out/train_summary.json``)."""
    if folds == 1 or folds < 0:
        raise InputError(f"folds must be 0 (none) or at least 2, got {folds}")
    start = time.perf_counter()
    data = critic_data(paths, hand, show_progress)
    model = load_hand(hand=hand)
    config = CriticConfig(
        hand=hand, features=feature_count(model), width=width, dropout=dropout, members=members, protocol=data.protocol
    )
    if data.x.shape[1] != config.features:
        raise InputError(f"features of length {data.x.shape[1]}, the {hand} critic reads {config.features}")
    fit = {"epochs": epochs, "lr": lr, "weight_decay": weight_decay}
    summary = {
        "hand": hand,
        "protocol": data.protocol,
        "files": ["/".join(Path(p).resolve().parts[-2:]) for p in paths],  # no machine paths
        "objects": len(data.names),
        "grasps": len(data.y),
        "success_rate": float(data.y.mean()),
        "settings": {**fit, "width": width, "dropout": dropout, "members": members, "seed": seed},
    }
    if folds:
        summary["cross_validation"] = cross_validate(data, config, folds, seed, **fit)
    critic = fit_critic(data.x, data.y, config, seed=seed, **fit)
    out = Path(out)
    critic.save_pretrained(out)
    summary["train_seconds"] = time.perf_counter() - start
    write_json(out / "train_summary.json", summary)
    atomic_write_text(out / "MODEL_CARD.md", _card(summary, config, command, notes))
    return summary


def _card(s: dict, config: CriticConfig, command: str, notes: str = "") -> str:
    cv = s.get("cross_validation")
    cv_text = ""
    if cv:
        k = KEEP
        cv_text = (
            f"\n- **On objects it did not see** ({cv['folds']} folds over the objects): within-object AUC "
            f"{cv['within_object_auc']:.3f}; of each object's candidates, the {k} it ranks first hold "
            f"{cv[f'top{k}_critic']:.3f}, the contact gap's {k} first {cv[f'top{k}_contact_gap']:.3f}, the {k} "
            f"first drawn {cv[f'top{k}_drawn_order']:.3f}, the best possible {k} {cv[f'top{k}_best_possible']:.3f}"
        )
    params = sum(p.numel() for p in GraspCritic(config).parameters())
    return f"""# evograsp grasp critic

- **Hand**: {config.hand}; {config.features} features a grasp (`evograsp.models.critic.critic_features`)
- **Predicts**: Suc.6 by protocol `{config.protocol}`
- **Network**: {config.members} MLPs {config.features} → {config.width} → {config.width} → 1 (dropout
  {config.dropout}), their logits averaged ({params / 1e6:.2f} M parameters, fp32)
- **Data**: {s["grasps"]} judged grasps on {s["objects"]} objects (success rate {s["success_rate"]:.3f}){cv_text}
- **Training**: {s["settings"]["epochs"]} epochs a member, AdamW lr {s["settings"]["lr"]}, weight decay
  {s["settings"]["weight_decay"]}, seed {s["settings"]["seed"]}; {s["train_seconds"]:.0f} s on 2 CPU cores
- **Command**: `{command}`
""" + (f"\n{notes.strip()}\n" if notes.strip() else "")
