"""The grasp data engine: propose → refine → judge → keep, per object, resumable.

For every object and proposer, ``num`` grasps of the run's hand are proposed (the guided few-step
samples of that hand's model — ``model`` or its shipped consistency model —, or the optimizer from
random starts), refined by the projection out of the object, and judged with the default protocol
(v3). Every proposal is kept in the object's shard with its
provenance (proposer, energies, verdicts); the successes (Suc.6: admissible and held in all six
directions) are merged into ``grasps.safetensors``, the canonical format that ``data check``,
``eval``, ``view`` and ``train --format grasps`` read.

Run folder::

    synth_config.json     the settings; a resumed run must use the same ones
    meshes/               procedural meshes (STL), referred to by the grasp files
    objects/<name>.safetensors   one shard per finished object: every proposal and its verdicts
    skipped.json          objects that could not be used, with the one-line reason
    grasps.safetensors    the kept grasps of every finished object
    summary.json          proposals, kept, success rate per proposer, throughput

An object is finished when its shard exists (written atomically, after its judgement), so an
interrupted run resumes at the first unfinished object and makes the same grasps it would have.
The objects are first decomposed for the simulator in parallel (cached on disk), then proposed on and
judged a group at a time, the workers sharing one pool (``workers``, ``backend`` as ``evograsp eval``).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from evograsp.console import progress
from evograsp.data.format import GraspSet, ObjectRef
from evograsp.errors import InputError
from evograsp.jsonio import read_json, write_json
from evograsp.resumable import ResumableFolder
from evograsp.seeds import named_seed
from evograsp.synth.config import SynthConfig
from evograsp.synth.sources import SynthObject, evaluation_object

CONFIG_FILE = "synth_config.json"
GRASPS_FILE = "grasps.safetensors"
#: verdicts stored per proposal (``extra.<name>``), from the judge's per-grasp arrays
VERDICTS = ("suc6", "suc1", "admissible", "pen_mm", "pregrasp_pen_mm", "squeeze_drift_mm", "approach_drift_mm")


def proposer_model(cfg: SynthConfig):
    """The ``model`` proposer's model: ``cfg.model``, or the shipped consistency model of ``cfg.hand``; an
    :class:`InputError` (one line) when it is another hand's model, an
    :class:`~evograsp.errors.EvograspError` when the hand has no shipped model."""
    from evograsp.models.shipped import load_model
    from evograsp.sampling import check_model_hand

    model = load_model(cfg.model or None, hand=cfg.hand)
    check_model_hand(model.config, cfg.hand, f"--model {cfg.model}" if cfg.model else "the shipped model")
    return model


def check_proposers(cfg: SynthConfig) -> None:
    """Whatever the proposers need, checked before anything is written: the model proposer's model exists
    and is the run's hand's (:func:`proposer_model`)."""
    if "model" in cfg.proposers:
        proposer_model(cfg)


@dataclass
class SynthResult:
    out: Path
    summary: dict
    kept: GraspSet | None
    skipped: dict[str, str] = field(default_factory=dict)


def _shard_path(out: Path, name: str) -> Path:
    safe = "".join(c if c.isalnum() or c in "+-_." else "_" for c in name)
    return out / "objects" / f"{safe}.safetensors"


def _relative(path: str, base: Path) -> str:
    """``path`` relative to ``base`` where possible (portable run folders), else absolute."""
    try:
        return os.path.relpath(path, base)
    except ValueError:  # another drive (Windows)
        return str(Path(path).resolve())


class _Proposers:
    """The proposers, built once per run (the model and hand load lazily; ``model``: the model proposer's,
    already loaded)."""

    def __init__(self, cfg: SynthConfig, model=None):
        self.cfg = cfg
        self._model = model
        self._sampler = None
        self._hand = None

    def hand(self):
        if self._hand is None:
            from evograsp.hand import load_hand

            self._hand = load_hand(hand=self.cfg.hand)
        return self._hand

    def propose(self, proposer: str, obj, name: str) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        # a seed of the object and proposer alone: the same grasps whatever the order or grouping of the run
        seed = named_seed(self.cfg.seed, proposer, name)
        if proposer == "model":
            if self._sampler is None:
                from evograsp.sampling import GraspSampler

                model = self._model if self._model is not None else proposer_model(self.cfg)
                # the sampler's hand is the model's, which proposer_model checked is the run's
                self._sampler = GraspSampler.raw(model, project_steps=self.cfg.project_steps)
            res = self._sampler.sample(obj, self.cfg.num, steps=self.cfg.steps, guided=True, seed=seed)
            return res.poses, {}
        from evograsp.sampling.projection import project_out
        from evograsp.synth.optimizer import optimize_grasps

        hand = self.hand()
        poses, energies = optimize_grasps(hand, obj, self.cfg.num, seed=seed, steps=self.cfg.optimizer_steps)
        if self.cfg.project_steps:
            poses = project_out(hand, poses, obj.collision_sdf, self.cfg.project_steps)  # as the judge collides it
        return poses, energies


def synth_folder(out: str | Path) -> ResumableFolder:
    """The run folder ``out``: resumed only with the settings it records (see :mod:`evograsp.resumable`)."""
    return ResumableFolder(
        out,
        CONFIG_FILE,
        holds="a synthesis",
        hint="resume with the same ones, pass --fresh to start over, or choose another --out",
        read=lambda stored: SynthConfig.from_dict(stored).to_dict(),
        lock_what="synthesis folder",
    )


def check_resumable(out: str | Path, cfg: SynthConfig, fresh: bool = False) -> None:
    """Refuse a run folder that holds a synthesis with other settings (unless ``fresh``); writes nothing,
    so a command can call it before it writes anything into the folder (its procedural meshes)."""
    if not fresh:
        synth_folder(out).check_settings(cfg.to_dict())


def clear_outputs(out: Path) -> None:
    """``--fresh``: remove what a run wrote into ``out`` (its shards, kept grasps, skipped objects and
    summary), nothing else."""
    for p in (out / "objects").glob("*.safetensors"):
        p.unlink()
    for name in (GRASPS_FILE, "skipped.json", "summary.json"):
        (out / name).unlink(missing_ok=True)


def verdict_tensors(result) -> dict[str, torch.Tensor]:
    """The judge's per-grasp :data:`VERDICTS` of an ``ObjectResult`` as stored in grasp files: lengths in
    mm as float32, the rest as bool."""
    return {
        v: torch.as_tensor(np.asarray(getattr(result, v)), dtype=torch.float32 if "mm" in v else torch.bool)
        for v in VERDICTS
    }


def shard_verdicts(result) -> dict[str, torch.Tensor]:
    """What a shard stores of a judgement: :func:`verdict_tensors` and the object's motion in each push
    (``displacement_mm``, ``rotation_deg``: (N, 6))."""
    return {
        **verdict_tensors(result),
        "displacement_mm": torch.as_tensor(result.displacement_mm, dtype=torch.float32),
        "rotation_deg": torch.as_tensor(result.rotation_deg, dtype=torch.float32),
    }


def _check_config(folder: ResumableFolder, cfg: SynthConfig, fresh: bool) -> None:
    out = folder.path
    check_resumable(out, cfg, fresh)
    if fresh:
        clear_outputs(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "objects").mkdir(exist_ok=True)
    folder.write_settings(cfg.to_dict())


def _judge(cfg: SynthConfig, items: list[tuple], workers, backend) -> dict:
    """Judge the group's proposals together; returns name → ObjectResult."""
    from evograsp.sim import evaluate_set

    refs, poses, index = [], [], []
    for k, (so, _, p, _, _) in enumerate(items):
        refs.append(ObjectRef(so.name, so.mesh, so.scale))
        poses.append(p)
        index.append(torch.full((len(p),), k, dtype=torch.long))
    grasps = GraspSet(torch.cat(poses), torch.cat(index), refs, hand=cfg.hand)
    res = evaluate_set(grasps, protocol=cfg.protocol or None, workers=workers, progress=False, backend=backend)
    return res.objects


def _write_shard(out: Path, cfg: SynthConfig, so: SynthObject, poses, proposer_ids, energies, cpu, result) -> Path:
    n = len(poses)
    extras = {"proposer": torch.as_tensor(proposer_ids, dtype=torch.int64), **shard_verdicts(result)}
    for k, v in energies.items():
        extras[f"energy.{k}"] = v.float()
    mesh = _relative(so.mesh, out / "objects")
    shard = GraspSet(
        poses.float(),
        torch.zeros(n, dtype=torch.long),
        [ObjectRef(so.name, mesh, so.scale)],
        extras,
        info={
            "source": so.source,
            "proposers": list(cfg.proposers),
            "protocol": result.protocol.version,
            "sim_seconds": float(result.sim_seconds),
            "propose_cpu_s": float(cpu),
            "error": result.error,
        },
        hand=cfg.hand,
    )
    return shard.save(_shard_path(out, so.name))


def _propose_object(props: _Proposers, cfg: SynthConfig, so: SynthObject):
    from evograsp.objects import load_object

    obj = load_object(so.mesh, so.scale, name=so.name)
    poses, ids, energies = [], [], {}
    for j, proposer in enumerate(cfg.proposers):
        p, e = props.propose(proposer, obj, so.name)
        poses.append(p.detach())
        ids.append(torch.full((len(p),), j, dtype=torch.long))
        for k, v in e.items():
            energies.setdefault(k, []).append((j, v.detach()))
    poses = torch.cat(poses)
    # energies of one proposer: NaN for the others' grasps
    merged = {}
    for k, parts in energies.items():
        col = torch.full((len(poses),), float("nan"))
        offsets = np.cumsum([0] + [cfg.num] * len(cfg.proposers))
        for j, v in parts:
            col[offsets[j] : offsets[j + 1]] = v.reshape(-1)
        merged[k] = col
    return poses, torch.cat(ids), merged


def _decompose(so: SynthObject) -> str | None:
    """Load ``so`` and decompose it for the simulator (both cached on disk); the error, if any."""
    from evograsp.objects import load_object

    try:
        load_object(so.mesh, so.scale, name=so.name).convex_parts  # noqa: B018 - computed and cached
    except InputError as e:
        return str(e)
    return None


def prepare_objects(objects: list[SynthObject], workers: int) -> dict[str, str]:
    """Decompose the objects in ``workers`` processes before the run (the judge's main-process step
    that would otherwise leave the workers idle); name → error of those that cannot be used."""
    import contextlib
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    errors = {}
    with contextlib.ExitStack() as stack:
        if workers <= 1 or len(objects) <= 1:
            results = map(_decompose, objects)
        else:
            ctx = multiprocessing.get_context("spawn")
            pool = stack.enter_context(ProcessPoolExecutor(min(workers, len(objects)), mp_context=ctx))
            results = pool.map(_decompose, objects)
        for so, err in zip(objects, progress(results, desc="preparing objects", total=len(objects), unit="obj")):
            if err:
                errors[so.name] = err
    return errors


def synthesize(
    objects: list[SynthObject],
    out: str | Path,
    cfg: SynthConfig = SynthConfig(),
    workers: int | None = None,
    backend: str = "process",
    fresh: bool = False,
    show_progress: bool = True,
    group: int = 8,
) -> SynthResult:
    """Make, judge and keep grasps for ``objects`` into the run folder ``out`` (see the module doc).

    ``group`` objects are judged together by one pool of workers (it does not change any result)."""
    if group < 1:
        raise InputError(f"group must be at least 1, got {group}")
    out = Path(out)
    refused = [o.name for o in objects if evaluation_object(o.name)]
    if refused:
        raise InputError(f"evaluation objects are never synthesised on: {', '.join(refused)}")
    names = [o.name for o in objects]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise InputError(f"two objects share a name: {', '.join(dup)}")
    # the model proposer's model, checked before anything is written (another hand's is one line)
    model = proposer_model(cfg) if "model" in cfg.proposers else None
    with synth_folder(out) as folder:  # two processes never synthesise into one folder
        return _synthesize(objects, folder, cfg, workers, backend, fresh, show_progress, group, model)


def _synthesize(
    objects, folder: ResumableFolder, cfg: SynthConfig, workers, backend, fresh, show_progress, group, model=None
) -> SynthResult:
    from evograsp.sim.parallel import default_workers

    out = folder.path
    _check_config(folder, cfg, fresh)
    skipped_path = out / "skipped.json"
    skipped: dict[str, str] = read_json(skipped_path) if skipped_path.exists() else {}
    todo = [o for o in objects if not _shard_path(out, o.name).exists() and o.name not in skipped]
    for name, err in prepare_objects(todo, default_workers() if workers is None else workers).items():
        skipped[name] = err
        print(f"skipped {name}: {err}", flush=True)
    todo = [o for o in todo if o.name not in skipped]
    write_json(skipped_path, skipped)
    props = _Proposers(cfg, model)
    bar = progress(total=len(objects), desc="synth", unit="obj", initial=len(objects) - len(todo))
    if not show_progress:
        bar.disable = True
    for g in range(0, len(todo), group):
        items = []
        for so in todo[g : g + group]:
            c0 = time.process_time()
            try:
                poses, ids, energies = _propose_object(props, cfg, so)
            except InputError as e:
                skipped[so.name] = str(e)
                print(f"skipped {so.name}: {e}", flush=True)
                bar.update(1)
                continue
            items.append((so, ids, poses, energies, time.process_time() - c0))
        if items:
            results = _judge(cfg, items, workers, backend)
            for so, ids, poses, energies, cpu in items:
                r = results[so.name]
                if r.error:
                    skipped[so.name] = r.error
                    print(f"skipped {so.name}: {r.error}", flush=True)
                else:
                    _write_shard(out, cfg, so, poses, ids, energies, cpu, r)
                bar.update(1)
        write_json(skipped_path, skipped)
    bar.close()
    kept, summary = collect(out, objects, cfg, skipped)
    write_json(out / "summary.json", summary)
    return SynthResult(out, summary, kept, skipped)


def collect(out: Path, objects: list[SynthObject], cfg: SynthConfig, skipped: dict[str, str]):
    """Merge the finished shards' successes into ``grasps.safetensors``; the run's summary."""
    per = {p: {"proposed": 0, "kept": 0} for p in cfg.proposers}
    poses, index, refs, extras = [], [], [], {}
    per_object, sim_seconds, propose_seconds = {}, 0.0, 0.0
    for so in objects:
        path = _shard_path(out, so.name)
        if not path.exists():
            continue
        shard = GraspSet.load(path)
        keep = shard.extras["suc6"].bool()
        sim_seconds += float(shard.info.get("sim_seconds", 0.0))
        propose_seconds += float(shard.info.get("propose_cpu_s", 0.0))
        for j, p in enumerate(cfg.proposers):
            mine = shard.extras["proposer"] == j
            per[p]["proposed"] += int(mine.sum())
            per[p]["kept"] += int((mine & keep).sum())
        per_object[so.name] = {"proposed": len(shard), "kept": int(keep.sum())}
        if not keep.any():
            continue
        k = len(refs)
        refs.append(ObjectRef(so.name, _relative(so.mesh, out), so.scale))
        poses.append(shard.poses[keep])
        index.append(torch.full((int(keep.sum()),), k, dtype=torch.long))
        for name, v in shard.extras.items():
            extras.setdefault(name, []).append(v[keep])
    for p in per.values():
        p["success_rate"] = p["kept"] / p["proposed"] if p["proposed"] else float("nan")
    kept = None
    if poses:
        common = {k: torch.cat(v) for k, v in extras.items() if len(v) == len(poses)}
        kept = GraspSet(
            torch.cat(poses),
            torch.cat(index),
            refs,
            common,
            info={"synth": cfg.to_dict(), "proposers": list(cfg.proposers), "kind": "evograsp.synth"},
            hand=cfg.hand,
        )
        kept.save(out / GRASPS_FILE)
    n_kept = sum(p["kept"] for p in per.values())
    summary = {
        "config": cfg.to_dict(),
        "objects": len(objects),
        "finished": len(per_object),
        "skipped": dict(skipped),
        "proposers": per,
        "kept": n_kept,
        # CPU seconds: proposing + refining in the main process, simulating in the workers
        "propose_cpu_s": propose_seconds,
        "sim_cpu_s": sim_seconds,
        "kept_per_cpu_s": n_kept / (sim_seconds + propose_seconds) if sim_seconds > 0 else float("nan"),
        "per_object": per_object,
    }
    return kept, summary
