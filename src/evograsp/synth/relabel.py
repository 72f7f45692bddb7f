"""Re-judge a grasp file with today's judge (``evograsp data relabel``): every grasp's verdicts anew, the
grasps that pass kept.

The models learn from the verdicts a grasp file carries, so a file judged by an earlier judge (an older
protocol, or a hand judged before it had its own dynamics) teaches what that judge passed. ``relabel``
brings such a file up to the current judge: each object's grasps are simulated again (with the file's own
waypoints where it has them), every grasp is stored with its new verdicts, and the ones that pass Suc.6
are merged into ``grasps.safetensors``, which ``train --format grasps`` reads.

Run folder::

    relabel_config.json          the settings (source file and its SHA-256, protocol, hand)
    objects/<name>.safetensors   one shard per finished object: all its grasps and their new verdicts
    skipped.json                 objects that could not be simulated, with the one-line reason
    grasps.safetensors           the grasps that pass
    summary.json                 grasps given, kept and the pass rate, before and now, per object

An object is finished when its shard exists (written atomically after its judgement), so an interrupted
run resumes at the first unfinished object with the same verdicts it would have given; the folder is
locked against a second process and refuses other settings, as the data engine's is.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import torch

from evograsp.console import progress
from evograsp.data.format import GraspSet, ObjectRef, check_hand
from evograsp.errors import InputError
from evograsp.jsonio import read_json, write_json
from evograsp.resumable import ResumableFolder
from evograsp.synth.engine import GRASPS_FILE, VERDICTS, _relative, _shard_path, clear_outputs, shard_verdicts

CONFIG_FILE = "relabel_config.json"
#: the source's per-grasp extras a relabelling replaces (the old judge's verdicts and measurements)
REPLACED = (*VERDICTS, "displacement_mm", "rotation_deg")


@dataclass(frozen=True)
class RelabelResult:
    out: Path
    summary: dict
    kept: GraspSet | None
    skipped: dict[str, str]


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def relabel_folder(out: str | Path) -> ResumableFolder:
    return ResumableFolder(
        out,
        CONFIG_FILE,
        holds="a relabelling",
        hint="resume with the same ones, pass --fresh to start over, or choose another --out",
        lock_what="relabel folder",
    )


def relabel(
    source: str | Path,
    out: str | Path,
    protocol: str | None = None,
    hand: str | None = None,
    workers: int | None = None,
    backend: str = "process",
    fresh: bool = False,
    group: int = 8,
    show_progress: bool = True,
) -> RelabelResult:
    """Judge every grasp of the grasp file ``source`` with ``protocol`` (None: the current default) into the
    run folder ``out`` (see the module doc). ``hand``: the hand the file must be of (None: its own); a
    file of another hand is a one-line error, raised like every bad input before anything is written.
    ``group`` objects are judged together by one pool of workers (it does not change any verdict)."""
    from evograsp.sim.protocol import get_protocol

    if group < 1:
        raise InputError(f"group must be at least 1, got {group}")
    source = Path(source)
    grasps = GraspSet.load(source)
    if hand is not None:
        check_hand(grasps, hand, source)
    names = [o.name for o in grasps.objects]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise InputError(f"{source}: two objects share a name: {', '.join(dup)}")
    version = get_protocol(protocol).version
    settings = {"source": str(source.resolve()), "source_sha256": _sha256(source), "protocol": version}
    settings["hand"] = grasps.hand
    out = Path(out)
    with relabel_folder(out) as folder:
        if fresh:
            clear_outputs(out)
        else:
            folder.check_settings(settings)
        (out / "objects").mkdir(parents=True, exist_ok=True)
        folder.write_settings(settings)
        return _relabel(grasps, out, version, settings["source"], workers, backend, group, show_progress)


def _relabel(
    grasps: GraspSet, out: Path, version: str, source: str, workers, backend, group, show_progress
) -> RelabelResult:
    from evograsp.sim import evaluate_set

    skipped_path = out / "skipped.json"
    skipped: dict[str, str] = read_json(skipped_path) if skipped_path.exists() else {}
    todo = [
        k
        for k, ref in enumerate(grasps.objects)
        if len(grasps.indices_of(k)) and ref.name not in skipped and not _shard_path(out, ref.name).exists()
    ]
    used = sum(1 for n in grasps.counts() if n)
    bar = progress(total=used, desc="relabel", unit="obj", initial=used - len(todo))
    if not show_progress:  # (a bar made disabled, EVOGRASP_NO_PROGRESS=1, cannot be turned on)
        bar.disable = True
    for g in range(0, len(todo), group):
        ks = todo[g : g + group]
        idx = torch.cat([grasps.indices_of(k) for k in ks])
        sub = grasps.subset(idx)
        res = evaluate_set(sub, protocol=version, workers=workers, progress=False, backend=backend)
        for k in ks:
            ref = grasps.objects[k]
            r = res.objects[ref.name]
            if r.error:
                skipped[ref.name] = r.error
                print(f"skipped {ref.name}: {r.error}", flush=True)
            else:
                _write_shard(out, grasps, k, r)
            bar.update(1)
        write_json(skipped_path, skipped)
    bar.close()
    kept, summary = collect(out, grasps, version, source, skipped)
    write_json(out / "summary.json", summary)
    return RelabelResult(out, summary, kept, skipped)


def _write_shard(out: Path, grasps: GraspSet, k: int, result) -> Path:
    idx = grasps.indices_of(k)
    ref = grasps.objects[k]
    extras = {name: v[idx] for name, v in grasps.extras.items() if name not in REPLACED}
    if "suc6" in grasps.extras:  # the old verdict, for the summary's before / now
        extras["previous_suc6"] = grasps.extras["suc6"][idx].bool()
    extras.update(shard_verdicts(result))
    shard = GraspSet(
        grasps.poses[idx],
        torch.zeros(len(idx), dtype=torch.long),
        [ObjectRef(ref.name, _relative(ref.mesh, out / "objects") if ref.mesh else "", ref.scale)],
        extras,
        info={"protocol": result.protocol.version, "sim_seconds": float(result.sim_seconds)},
        hand=grasps.hand,
    )
    return shard.save(_shard_path(out, ref.name))


def collect(out: Path, grasps: GraspSet, version: str, source: str, skipped: dict[str, str]):
    """Merge the finished shards' passing grasps into ``grasps.safetensors``; the run's summary."""
    poses, index, refs, extras, per_object = [], [], [], {}, {}
    given = kept_n = before_n = 0
    for ref in grasps.objects:
        path = _shard_path(out, ref.name)
        if not path.exists():
            continue
        shard = GraspSet.load(path)
        keep = shard.extras["suc6"].bool()
        before = int(shard.extras["previous_suc6"].sum()) if "previous_suc6" in shard.extras else None
        per_object[ref.name] = {"given": len(shard), "kept": int(keep.sum()), "passed_before": before}
        given, kept_n = given + len(shard), kept_n + int(keep.sum())
        before_n += before or 0
        if not keep.any():
            continue
        k = len(refs)
        refs.append(ObjectRef(ref.name, _relative(shard.objects[0].mesh, out) if ref.mesh else "", ref.scale))
        poses.append(shard.poses[keep])
        index.append(torch.full((int(keep.sum()),), k, dtype=torch.long))
        for name, v in shard.extras.items():
            extras.setdefault(name, []).append(v[keep])
    kept = None
    if poses:
        common = {k: torch.cat(v) for k, v in extras.items() if len(v) == len(poses)}
        info = {"kind": "evograsp.relabel", "protocol": version, "source": source}
        kept = GraspSet(torch.cat(poses), torch.cat(index), refs, common, info=info, hand=grasps.hand)
        kept.save(out / GRASPS_FILE)
    else:
        (out / GRASPS_FILE).unlink(missing_ok=True)
    summary = {
        "protocol": version,
        "hand": grasps.hand,
        "objects": sum(1 for n in grasps.counts() if n),  # those with grasps
        "finished": len(per_object),
        "skipped": dict(skipped),
        "given": given,
        "kept": kept_n,
        "pass_rate": kept_n / given if given else float("nan"),
        "passed_before": before_n if any(o["passed_before"] is not None for o in per_object.values()) else None,
        "per_object": per_object,
    }
    return kept, summary
