"""Evolution benchmarks (default protocol unless ``protocol=``): the evolution curve (paper Fig. 3), the degraded model
(Fig. 6), a region preference, the hyperparameter table in small, and one round's time split.

Each object evolves its own adapter (per-object mode) or all share one (dataset mode); every round is
judged on a held-out sample drawn with seeds of its own, never on the grasps it trained on.
"""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from evograsp.benchmarks.common import Table, machine, protocol_version, save_result
from evograsp.benchmarks.plots import plot_evolution, plot_hyper
from evograsp.hpo import (
    EvolveConfig,
    Evolver,
    Region,
    RegionPreference,
    SimPreference,
    evolve_runs,
    plan_runs,
    sim_evaluator,
    touches_region,
)
from evograsp.models import GraspModel
from evograsp.objects import GraspObject
from evograsp.physics.terms import CONTACT_TOLERANCE
from evograsp.plotting import pyplot, save_figure
from evograsp.sampling import GraspSampler

#: the evolution benchmarks' evaluation objects: fixed before any evolution run looked at them (two of
#: each evaluation set: MultiDex test, the DexGraspNet sample's mug at two of its five scales, the
#: held-out procedural stream); no evolution default was chosen on any of them
EVALUATION_SET = (
    ("multidex-test", "contactdb+camera"),
    ("dexgraspnet", 0),
    ("procedural-heldout", 10),
    ("multidex-test", "contactdb+rubber_duck"),
    ("dexgraspnet", 3),
    ("procedural-heldout", 11),
)
#: the objects the evolution defaults are chosen on: MultiDex training objects and procedural training
#: objects, never an evaluation object (checked when loaded); the first four are the tuning runs' set
TUNING_SET = (
    ("multidex-train", "contactdb+alarm_clock"),
    ("procedural-train", 10),
    ("multidex-train", "contactdb+elephant"),
    ("procedural-train", 4),
    ("multidex-train", "contactdb+hammer"),
    ("procedural-train", 9),
)
#: what ``evograsp bench --evolution-objects`` accepts
OBJECT_SETS = ("evaluation", "tuning", "multidex")


def evolution_objects(
    which: str = "evaluation", root=None, dexgraspnet_root=None, limit: int | None = None
) -> list[GraspObject]:
    """The objects of an evolution object set: ``evaluation`` (:data:`EVALUATION_SET`), ``tuning``
    (:data:`TUNING_SET`, refused if it ever held an evaluation object) or ``multidex`` (the first six
    MultiDex test objects, the benchmark's set before 2026-12-16); the first ``limit`` of them."""
    from evograsp.benchmarks.common import multidex_root, multidex_test_objects
    from evograsp.errors import InputError
    from evograsp.objects import load_object, object_from_mesh
    from evograsp.objects.procedural import procedural_mesh

    if which not in OBJECT_SETS:
        raise InputError(f"evolution objects must be one of {', '.join(OBJECT_SETS)}, got {which!r}")
    if which == "multidex":
        return multidex_test_objects(root, 6)[:limit]
    spec = (EVALUATION_SET if which == "evaluation" else TUNING_SET)[:limit]
    datasets: dict = {}

    def refs(kind: str):
        if kind not in datasets:
            from evograsp.data import load_dataset
            from evograsp.paths import find_data

            if kind == "dexgraspnet":
                dgn = dexgraspnet_root or find_data("dexgraspnet_sample")
                if dgn is None:
                    raise InputError("the evaluation objects need the DexGraspNet sample: pass --dexgraspnet-root")
                datasets[kind] = load_dataset("dexgraspnet", dgn).objects
            else:
                split = kind.split("-", 1)[1]
                datasets[kind] = {r.name: r for r in load_dataset("multidex", multidex_root(root), split=split).objects}
        return datasets[kind]

    out = []
    for kind, key in spec:
        if kind.startswith("procedural-"):
            ps, mesh = procedural_mesh(kind.split("-", 1)[1], key)
            out.append(object_from_mesh(mesh, ps.name))
        else:
            ref = refs(kind)[key]
            out.append(load_object(ref.mesh, ref.scale, name=ref.name))
    if which == "tuning":
        from evograsp.synth.sources import evaluation_object

        bad = [o.name for o in out if evaluation_object(o.name)]
        if bad:
            raise InputError(f"the tuning set holds evaluation objects: {bad}")
    return out


def seed_stats(values) -> tuple[float, float]:
    """(mean, standard error of the mean) of per-seed values (SE 0 for one seed)."""
    v = np.asarray(list(values), dtype=np.float64)
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else 0.0


def _evolve_objects(
    base: str,
    objects: list[GraspObject],
    cfg: EvolveConfig,
    out: Path,
    source_for,
    evaluator_for,
    fresh: bool = True,
    desc: str = "",
) -> dict[str, list[dict]]:
    """Per-round logs per object name. In dataset mode (``cfg.mode``: an object-independent source and
    evaluator) each object's log is the shared run's with that object's held-out means as ``eval_*``."""
    plans = plan_runs(objects, cfg.mode, out, nested=True)
    results = evolve_runs(
        base,
        plans,
        cfg,
        lambda plan: source_for(plan.objects[0]),
        lambda plan: evaluator_for(plan.objects[0]),
        fresh=fresh,
        desc=desc or "evolving objects",
    )
    if cfg.mode == "dataset":
        (log,) = (res.records for res in results)

        def of(r: dict, name: str) -> dict:
            own = r.get("eval_objects", {}).get(name) or {k[5:]: v for k, v in r.items() if k.startswith("eval_")}
            return {
                **{k: v for k, v in r.items() if not k.startswith("eval_")},
                **{f"eval_{k}": v for k, v in own.items()},
            }

        return {o.name: [of(r, o.name) for r in log] for o in objects}
    return {res.plan.objects[0].name: res.records for res in results}


def _mean_curve(logs: dict[str, list[dict]], key: str) -> list[float]:
    """Per round, the mean over objects of ``key``; NaN for a round without it (eval_every > 1)."""
    rounds = min(len(v) for v in logs.values())
    out = []
    for r in range(rounds):
        vals = [logs[o][r][key] for o in logs if logs[o][r].get(key) is not None]
        out.append(float(np.mean(vals)) if vals else float("nan"))
    return out


def sim_source(cfg: EvolveConfig, protocol=None, workers: int | None = None) -> SimPreference:
    """The shake-test preference of a configuration (its label rule and top k)."""
    return SimPreference(
        top_k=cfg.top_k, protocol=protocol, workers=workers, rule=cfg.labels, depth_weight=cfg.depth_weight
    )


def _seed_runs(seeds, cfg: EvolveConfig, run_dir: Path, one) -> list[tuple[int, dict[str, list[dict]]]]:
    """(seed, per-object logs) of each seed: ``one(cfg, folder)`` runs one; a single seed (or None: the
    configuration's own) keeps the run folders where they always were, several go to ``seed_<s>/``."""
    seeds = [cfg.seed] if not seeds else list(seeds)
    if len(seeds) == 1:
        return [(seeds[0], one(replace(cfg, seed=seeds[0]), run_dir))]
    return [(s, one(replace(cfg, seed=s), run_dir / f"seed_{s}")) for s in seeds]


def _seed_summary(runs, keys: dict[str, str]) -> dict:
    """Per round means over seeds (and standard errors) of each ``{name: log key}``, each seed's curve,
    and each seed's change from round 0 to the last round with its mean and standard error."""
    out: dict = {"seeds": [s for s, _ in runs]}
    per_seed = {str(s): {n: _mean_curve(logs, k) for n, k in keys.items()} for s, logs in runs}
    for n in keys:
        curves = np.array([per_seed[str(s)][n] for s, _ in runs])
        out[n] = [float(x) for x in curves.mean(0)]
        out[f"{n}_se"] = [seed_stats(c)[1] for c in curves.T]
        changes = curves[:, -1] - curves[:, 0]
        out[f"{n}_change_per_seed"] = [float(c) for c in changes]
        out[f"{n}_change_mean"], out[f"{n}_change_se"] = seed_stats(changes)
    out["per_seed"] = {s: {**v, "per_object": logs} for (s, v), (_, logs) in zip(per_seed.items(), runs)}
    return out


def evolution_curve(
    cm: str,
    objects: list[GraspObject],
    out: Path,
    cfg: EvolveConfig | None = None,
    name: str = "evolution",
    workers: int | None = None,
    protocol=None,
    seeds: list[int] | None = None,
    object_set: str | None = None,
) -> dict:
    """The evolution curve: held-out Suc.6 and Pen. per round, mean over objects; with several
    ``seeds`` the mean over seeds (``suc6``, ``pen_mm``), their standard errors (``suc6_se``) and each
    seed's gain (``suc6_gain_per_seed``; ``suc6_gain`` is their mean, ``suc6_gain_se`` its error)."""
    cfg = cfg or EvolveConfig()

    def one(c: EvolveConfig, folder: Path) -> dict[str, list[dict]]:
        return _evolve_objects(
            cm,
            objects,
            c,
            folder,
            lambda o: sim_source(c, protocol, workers),
            lambda o: sim_evaluator(protocol, workers=workers),
            desc=f"{name} seed {c.seed}",
        )

    runs = _seed_runs(seeds, cfg, Path(out) / name, one)
    summ = _seed_summary(runs, {"suc6": "eval_suc6", "pen_mm": "eval_pen_mm", "train_suc6": "suc6"})
    suc, pen = summ["suc6"], summ["pen_mm"]
    collapses = {str(s): [r["round"] for o in logs.values() for r in o if r.get("collapse")] for s, logs in runs}
    data = {
        "benchmark": name,
        "protocol": protocol_version(protocol),
        "model": cm,
        "config": cfg.to_dict(),
        "mode": cfg.mode,  # also inside the config: kept beside it for the readers of older files
        **({"object_set": object_set} if object_set else {}),
        "objects": [o.name for o in objects],
        "suc6": suc,
        "pen_mm": pen,
        "suc6_gain": suc[-1] - suc[0],
        "pen_change_mm": pen[-1] - pen[0],
        "suc6_se": summ["suc6_se"],
        "pen_mm_se": summ["pen_mm_se"],
        "suc6_gain_se": summ["suc6_change_se"],
        "suc6_gain_per_seed": summ["suc6_change_per_seed"],
        "pen_change_per_seed": summ["pen_mm_change_per_seed"],
        "train_suc6": summ["train_suc6"],
        "seeds": summ["seeds"],
        "collapses": collapses,
        "per_object": runs[0][1],
        "per_seed": summ["per_seed"],
        "machine": machine(),
    }
    rows = [[r, suc[r], summ["suc6_se"][r], pen[r], summ["pen_mm_se"][r]] for r in range(len(suc))]
    gains = ", ".join(f"seed {s}: {g:+.3f}" for s, g in zip(summ["seeds"], summ["suc6_change_per_seed"]))
    save_result(
        out,
        name,
        data,
        [
            Table(
                f"{name}: held-out Suc.6 and Pen. per round (mean over {len(objects)} objects and "
                f"{len(summ['seeds'])} seed(s), ± standard error over seeds)",
                ["round", "Suc.6", "± SE", "Pen. (mm)", "± SE"],
                rows,
            ),
            Table(
                f"{name}: gain after {len(suc) - 1} rounds",
                ["Suc.6 gain (mean)", "± SE", "per seed", "Pen. change (mm)"],
                [[data["suc6_gain"], data["suc6_gain_se"], gains, data["pen_change_mm"]]],
            ),
        ],
    )
    plot_evolution(data, Path(out) / f"{name}.png")
    plot_seed_curve(data, Path(out) / f"{name}_seeds.png")
    return data


def plot_seed_curve(data: dict, path: Path) -> Path:
    """Held-out Suc.6 per round: the mean over seeds with its standard error as error bars, each seed thin."""
    fig, ax = pyplot().subplots(figsize=(5.5, 3.6))
    for v in data.get("per_seed", {}).values():
        ax.plot(range(len(v["suc6"])), v["suc6"], color="0.75", lw=0.8)
    suc = data["suc6"]
    ax.errorbar(range(len(suc)), suc, yerr=data.get("suc6_se"), fmt="o-", capsize=3, lw=2, label="mean ± SE")
    ax.set_xlabel("round")
    ax.set_ylabel("held-out Suc.6")
    gains = ", ".join(f"{g:+.3f}" for g in data.get("suc6_gain_per_seed", []))
    ax.set_title(f"{data['benchmark']}: {len(data.get('seeds', [0]))} seed(s), gains {gains}", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend()
    return save_figure(fig, path)


def compare_degraded(degraded: dict, original: dict, out: Path) -> dict:
    """Fig. 6: the degraded model's curve against the original model's line (its round-0 Suc.6, not
    evolved) and against the original's own evolution curve; adds the verdicts to degraded.json (with
    several seeds, each seed's too: ``ends_above_original_start_per_seed``)."""
    deg, orig = degraded["suc6"], original["suc6"]
    per_seed = degraded.get("per_seed", {})
    degraded = {
        **degraded,
        "original_suc6": orig,
        "original_start": orig[0],
        "ends_above_original_start": deg[-1] > orig[0],
        "ends_above_original_evolved": deg[-1] > orig[-1],
        "ends_above_original_start_per_seed": [bool(v["suc6"][-1] > orig[0]) for v in per_seed.values()],
    }
    rows = [[r, deg[r], degraded["pen_mm"][r], orig[0], orig[r] if r < len(orig) else None] for r in range(len(deg))]
    save_result(
        out,
        "degraded",
        degraded,
        [
            Table(
                "Degraded model: held-out Suc.6 per round vs the original model",
                [
                    "round",
                    "Suc.6 degraded",
                    "Pen. (mm) degraded",
                    "Suc.6 original (start)",
                    "Suc.6 original (evolving)",
                ],
                rows,
            )
        ],
    )
    plot_curves(
        {
            "degraded model (evolving)": deg,
            "original model (not evolved)": [orig[0]] * len(deg),
            "original model (evolving)": orig,
        },
        "held-out Suc.6",
        Path(out) / "degraded_vs_original.png",
    )
    return degraded


def plot_curves(curves: dict[str, list[float]], ylabel: str, path: Path) -> Path:
    fig, ax = pyplot().subplots(figsize=(5.5, 3.6))
    for label, ys in curves.items():
        flat = len(set(ys)) == 1 and len(ys) > 1
        ax.plot(range(len(ys)), ys, "--" if flat else "o-", label=label)
    ax.set_xlabel("round")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend()
    return save_figure(fig, path)


def forbidden_region(cm: str, obj: GraspObject, radius: float = 0.025, num: int = 64, seed: int = 0) -> Region:
    """A sphere on the object's surface where the starting model's grasps touch it most (so there is
    something to unlearn): the cloud point with the most hand contacts within ``radius``."""
    from evograsp.hand import load_hand

    res = GraspSampler(GraspModel.from_pretrained(cm)).sample(obj, num, steps=4, guided=True, seed=seed)
    pts = load_hand().surface_points(res.poses).detach()
    contact = pts[obj.sdf(pts).detach() < CONTACT_TOLERANCE]
    if len(contact) == 0:
        c = obj.points[0]
    else:
        counts = (torch.cdist(obj.points, contact) < radius).sum(-1)
        c = obj.points[int(counts.argmax())]
    return Region("sphere", tuple(float(x) for x in c), radius)


def region_benchmark(
    cm: str,
    objects: list[GraspObject],
    out: Path,
    cfg: EvolveConfig | None = None,
    workers: int | None = None,
    protocol=None,
    seeds: list[int] | None = None,
) -> dict:
    """A region preference: the share of held-out grasps touching a forbidden region per round (and
    Suc.6); with several ``seeds`` means over seeds, their standard errors and each seed's change.
    Always per object, whatever ``cfg.mode``: each object has a region of its own."""
    cfg = replace(cfg or EvolveConfig(), mode="per-object")
    regions = {o.name: forbidden_region(cm, o) for o in objects}

    def evaluator_for(obj):
        sim = sim_evaluator(protocol, workers=workers)
        region = regions[obj.name]

        def evaluate(o, poses):
            return {**sim(o, poses), "touching": touches_region(o, poses, region).float()}

        return evaluate

    def one(c: EvolveConfig, folder: Path) -> dict[str, list[dict]]:
        return _evolve_objects(
            cm,
            objects,
            c,
            folder,
            lambda o: RegionPreference(regions[o.name], sim_source(c, protocol, workers)),
            evaluator_for,
            desc=f"region preference seed {c.seed}",
        )

    runs = _seed_runs(seeds, cfg, Path(out) / "region", one)
    summ = _seed_summary(runs, {"touching": "eval_touching", "suc6": "eval_suc6", "pen_mm": "eval_pen_mm"})
    touch, suc = summ["touching"], summ["suc6"]
    drops = [1 - c[-1] / max(c[0], 1e-9) for c in (summ["per_seed"][str(s)]["touching"] for s in summ["seeds"])]
    data = {
        "benchmark": "region",
        "protocol": protocol_version(protocol),
        "config": cfg.to_dict(),
        "objects": [o.name for o in objects],
        "regions": {k: {"centre": v.a, "radius": v.b} for k, v in regions.items()},
        "touching": touch,
        "suc6": suc,
        "pen_mm": summ["pen_mm"],
        "touching_drop_relative": 1 - touch[-1] / max(touch[0], 1e-9),
        "suc6_change": suc[-1] - suc[0],
        "touching_se": summ["touching_se"],
        "suc6_se": summ["suc6_se"],
        "touching_drop_relative_per_seed": drops,
        "suc6_change_per_seed": summ["suc6_change_per_seed"],
        "suc6_change_se": summ["suc6_change_se"],
        "pen_change_mm": summ["pen_mm_change_mean"],
        "seeds": summ["seeds"],
        "per_object": runs[0][1],
        "per_seed": summ["per_seed"],
        "machine": machine(),
    }
    rows = [[r, touch[r], summ["touching_se"][r], suc[r], summ["suc6_se"][r]] for r in range(len(touch))]
    save_result(
        out,
        "region",
        data,
        [
            Table(
                "Region preference: share of held-out grasps touching the forbidden region "
                f"(mean over {len(objects)} objects and {len(summ['seeds'])} seed(s), ± SE over seeds)",
                ["round", "touching", "± SE", "Suc.6", "± SE"],
                rows,
            ),
            Table(
                "Region preference: change after the last round, per seed",
                ["seed", "touching drop (relative)", "Suc.6 change"],
                [[s, d, c] for s, d, c in zip(summ["seeds"], drops, summ["suc6_change_per_seed"])],
            ),
        ],
    )
    plot_curves({"touching the region": touch, "Suc.6": suc}, "share", Path(out) / "region.png")
    return data


#: (K, β, N_ft): the paper's grid in small
HYPER_GRID = tuple((k, b, n) for k in (2, 4) for b in (0.1, 1.0, 2.0) for n in (1, 5))


def hyperparameter_table(
    cm: str,
    objects: list[GraspObject],
    out: Path,
    base: EvolveConfig,
    grid=HYPER_GRID,
    workers: int | None = None,
    protocol=None,
) -> dict:
    """Each (K, β, N_ft) of ``grid`` replacing those of ``base``; everything else, the preference source's
    label rule, top k and depth weight and the mode included, is ``base``'s."""
    results = []
    for k, beta, n_ft in grid:
        cfg = replace(base, beta=beta, n_ft=n_ft, steps=k)
        tag = f"K{k}_beta{beta:g}_nft{n_ft}"
        logs = _evolve_objects(
            cm,
            objects,
            cfg,
            Path(out) / "hyper" / tag,
            lambda o, c=cfg: sim_source(c, protocol, workers),
            lambda o: sim_evaluator(protocol, workers=workers),
            desc=tag,
        )
        suc, pen = _mean_curve(logs, "eval_suc6"), _mean_curve(logs, "eval_pen_mm")
        results.append(
            {
                "K": k,
                "beta": beta,
                "n_ft": n_ft,
                "suc6_start": suc[0],
                "suc6_end": suc[-1],
                "suc6_gain": suc[-1] - suc[0],
                "pen_start": pen[0],
                "pen_end": pen[-1],
            }
        )
    # config: what the rows share (kl, pull, …); each row replaces K, β and N_ft
    data = {
        "benchmark": "hyperparameters",
        "protocol": protocol_version(protocol),
        "rounds": base.rounds,
        "mode": base.mode,  # also inside the config: kept beside it for the readers of older files
        "objects": [o.name for o in objects],
        "rows": results,
        "config": base.to_dict(),
        "machine": machine(),
    }
    rows = [
        [r["K"], r["beta"], r["n_ft"], r["suc6_start"], r["suc6_end"], r["suc6_gain"], r["pen_end"]] for r in results
    ]
    save_result(
        out,
        "hyperparameters",
        data,
        [
            Table(
                f"Hyperparameters ({base.rounds} rounds, {len(objects)} objects)",
                ["K", "β", "N_ft", "Suc.6 start", "Suc.6 end", "gain", "Pen. end (mm)"],
                rows,
            )
        ],
    )
    plot_hyper(data, Path(out) / "hyperparameters.png")
    return data


def stored_curve(
    out: Path,
    name: str,
    cfg: EvolveConfig,
    objects: list[GraspObject],
    protocol=None,
    seeds: list[int] | None = None,
) -> dict | None:
    """A finished curve benchmark in ``out`` run with this configuration on these objects, else None."""
    import json

    path = Path(out) / f"{name}.json"
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    same = (
        data.get("config") == json.loads(json.dumps(cfg.to_dict()))
        and (seeds is None or data.get("seeds", [cfg.seed]) == list(seeds))
        and data.get("objects") == [o.name for o in objects]
        # a file written before the mode lived in the config says it only beside it
        and data.get("mode", "per-object") == cfg.mode
        and data.get("protocol", "v1") == protocol_version(protocol)
    )
    return data if same else None


def round_timing(cm: str, obj: GraspObject, out: Path, repeats: int = 3, protocol=None) -> dict:
    """One round: 32 grasps, K = 4, sim labels, N_ft = 1 — split between sampling, simulation, finetuning."""
    cfg = EvolveConfig(rounds=repeats, num=32, steps=4, n_ft=1)
    run = Path(out) / "round_timing"
    if run.exists():
        shutil.rmtree(run)
    ev = Evolver(cm, [obj], sim_source(cfg, protocol), cfg, run, evaluator=None)
    recs = [ev.run_round(r) for r in range(1, repeats + 1)]
    keys = ("time_sampling_s", "time_labelling_s", "time_finetuning_s")
    split = {k: float(np.median([r[k] for r in recs])) for k in keys}
    split["time_round_s"] = sum(split.values())
    data = {
        "benchmark": "round_timing",
        "protocol": protocol_version(protocol),
        "object": obj.name,
        "repeats": repeats,
        **split,
        "machine": machine(),
    }
    save_result(
        out,
        "round_timing",
        data,
        [
            Table(
                "One evolution round (32 grasps, K = 4, sim labels, N_ft = 1), median",
                ["sampling (s)", "simulation (s)", "finetuning (s)", "round (s)"],
                [[split[k] for k in (*keys, "time_round_s")]],
            )
        ],
    )
    return data
