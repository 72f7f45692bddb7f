"""The demo: generate → judge → evolve → report, on the generated object set, in minutes on a CPU."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from evograsp.console import progress, write_json
from evograsp.demo.objects import demo_objects
from evograsp.demo.report import best_and_worst, write_report
from evograsp.models import GraspModel
from evograsp.models.shipped import shipped_model_path
from evograsp.sampling import DEFAULT_OVERSAMPLE, DEFAULT_PROJECT_STEPS, GraspSampler
from evograsp.sim import get_protocol


@dataclass(frozen=True)
class DemoConfig:
    objects: tuple[str, ...] | None = None  # None = all
    grasps: int = 32
    steps: int = 4
    rounds: int = 3
    evolve_object: str = "bottle"
    teacher_steps: int = 100
    project_steps: int = DEFAULT_PROJECT_STEPS
    oversample: int = DEFAULT_OVERSAMPLE
    seed: int = 0
    workers: int | None = None

    @staticmethod
    def quick() -> DemoConfig:
        return DemoConfig(objects=("box", "bottle"), grasps=8, rounds=1, teacher_steps=10)


def _judge(obj, poses, workers):
    from evograsp.sim import evaluate_object, get_protocol

    return evaluate_object(obj, poses, protocol=get_protocol(), workers=workers, progress=False)


def run_demo(out: Path, cfg: DemoConfig = DemoConfig(), cm_path=None, teacher_path=None) -> Path:
    from evograsp.hpo import EvolveConfig, Evolver, SimPreference, sim_evaluator

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cm_path = Path(cm_path or shipped_model_path("consistency"))
    teacher_path = Path(teacher_path or shipped_model_path("teacher"))
    objs = demo_objects(list(cfg.objects) if cfg.objects else None)
    cm = GraspModel.from_pretrained(cm_path)
    # the grasp command's output, as a user gets it
    sampler = GraspSampler(cm, project_steps=cfg.project_steps, oversample=cfg.oversample)
    rows, views = [], []
    t_start = time.perf_counter()
    sampler.sample(objs[0], 2, steps=2, guided=True, seed=cfg.seed)  # warm-up: the timed calls below are steady-state
    for obj in progress(objs, desc="generate + judge", unit="obj"):
        sampler.objects([obj])
        for guided in (True, False):
            res = sampler.sample(obj, cfg.grasps, steps=cfg.steps, guided=guided, seed=cfg.seed)
            ev = _judge(obj, res.poses, cfg.workers)
            rows.append(
                {
                    "object": obj.name,
                    "mode": "guided" if guided else "real-time",
                    "suc6": float(ev.suc6.mean()),
                    "suc1": float(ev.suc1.mean()),
                    "pen_mm": float(ev.pen_mm.mean()),
                    "time_s": res.seconds,
                }
            )
            if guided:
                views.append((obj, res.poses, ev))
    # speed: the teacher (DDPM, guided) against the consistency model, same object, same grasp count
    # the models' own speed: neither side post-processes (the projection costs the same after either)
    teacher = GraspSampler(GraspModel.from_pretrained(teacher_path))
    raw = GraspSampler(cm)
    obj = objs[0]
    teacher.objects([obj])
    raw.objects([obj])
    speed = []
    for label, smp, steps, guided in progress(
        [
            (f"teacher DDPM-{cfg.teacher_steps} guided", teacher, cfg.teacher_steps, True),
            (f"CM-{cfg.steps} guided", raw, cfg.steps, True),
            (f"CM-{cfg.steps} real-time", raw, cfg.steps, False),
        ],
        desc="speed",
        unit="model",
    ):
        res = smp.sample(obj, cfg.grasps, steps=steps, guided=guided, seed=cfg.seed + 1)
        speed.append({"method": label, "time_s": res.seconds})
    # evolution: a few sim-labelled HPO rounds on one object, judged on held-out seeds
    evo_obj = next((o for o in objs if o.name == cfg.evolve_object), objs[-1])
    evo_cfg = EvolveConfig(rounds=cfg.rounds, num=cfg.grasps, eval_num=cfg.grasps, steps=cfg.steps, seed=cfg.seed)
    evo_dir = out / "evolve"
    if evo_dir.exists():
        import shutil

        shutil.rmtree(evo_dir)
    evo = Evolver(
        cm_path, [evo_obj], SimPreference(workers=cfg.workers), evo_cfg, evo_dir, sim_evaluator(workers=cfg.workers)
    ).run()
    summary = {
        "protocol": get_protocol().version,
        "config": cfg.__dict__,
        "results": rows,
        "speed": speed,
        "evolution": {"object": evo_obj.name, "rounds": evo},
        "seconds": time.perf_counter() - t_start,
        "models": {"consistency": str(cm_path), "teacher": str(teacher_path)},
    }
    write_json(out / "summary.json", summary)
    return write_report(out, summary, views)


__all__ = ["DemoConfig", "best_and_worst", "run_demo"]
