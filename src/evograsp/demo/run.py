"""The demo: generate → judge → evolve → report, on the generated object set, in minutes on a CPU."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from evograsp.console import progress, write_json
from evograsp.demo.objects import demo_objects
from evograsp.demo.report import best_and_worst, write_report
from evograsp.hand import DEFAULT_HAND
from evograsp.models import GraspModel
from evograsp.sampling import RAW_SAMPLING, SAMPLING, GraspSampler, SamplingConfig, sampling_defaults
from evograsp.sim import get_protocol


@dataclass(frozen=True)
class DemoConfig:
    objects: tuple[str, ...] | None = None  # None = all
    grasps: int = 32
    #: the student's sampling steps: the shared default (its pipeline: :meth:`sampling`)
    steps: int = SAMPLING.steps
    rounds: int = 3
    evolve_object: str = "bottle"
    teacher_steps: int = 100
    #: the teacher's pipelines run on this many objects (the first ones; its 100 guided steps are slow)
    teacher_objects: int = 1
    #: the student's post-processing; None: the hand's own (:func:`~evograsp.sampling.defaults.sampling_defaults`)
    project_steps: int | None = None
    oversample: int | None = None
    seed: int = 0
    workers: int | None = None
    #: the hand grasping (a registry name): its shipped models unless others are given (of that hand)
    hand: str = DEFAULT_HAND

    @staticmethod
    def quick() -> DemoConfig:
        return DemoConfig(objects=("box", "bottle"), grasps=8, rounds=1, teacher_steps=10)

    def sampling(self) -> SamplingConfig:
        """The student's default pipeline: the hand's defaults (:func:`~evograsp.sampling.defaults.sampling_defaults`,
        what ``evograsp grasp --hand`` gives) with this demo's steps and post-processing, the same unless they
        were changed."""
        own = sampling_defaults(self.hand)
        return own.replace(
            steps=self.steps,
            project_steps=own.project_steps if self.project_steps is None else self.project_steps,
            oversample=own.oversample if self.oversample is None else self.oversample,
        )

    def pipelines(self) -> list[tuple[str, str, SamplingConfig]]:
        """(name, "teacher" or "cm", settings) of every pipeline the demo judges and times, in its tables'
        order: the teacher and the student, each raw and with the default post-processing (the projection
        and over-sampling), and the student's real-time mode with it."""
        post = self.sampling()
        raw = RAW_SAMPLING.replace(steps=self.steps)
        teacher_raw = RAW_SAMPLING.replace(steps=self.teacher_steps)
        teacher_post = post.replace(steps=self.teacher_steps)
        realtime = post.replace(guided=False)
        return [
            (teacher_raw.label("teacher DDPM"), "teacher", teacher_raw),
            (teacher_post.label("teacher DDPM"), "teacher", teacher_post),
            (raw.label("CM"), "cm", raw),
            (post.label("CM"), "cm", post),
            (realtime.label("CM"), "cm", realtime),
        ]


def _judge(obj, poses, workers, hand: str = DEFAULT_HAND):
    from evograsp.sim import evaluate_object, get_protocol

    return evaluate_object(obj, poses, protocol=get_protocol(), workers=workers, progress=False, hand=hand)


def run_demo(out: Path, cfg: DemoConfig = DemoConfig(), cm_path=None, teacher_path=None) -> Path:
    """The demo for ``cfg.hand``: its shipped models unless ``cm_path`` / ``teacher_path`` are given
    (refused, before anything is written, when they make another hand's grasps)."""
    from evograsp.evolution import EvolveConfig, Evolver, SimPreference, sim_evaluator
    from evograsp.evolution.hands import hand_model
    from evograsp.hand import load_hand

    cm_path = hand_model(cm_path, cfg.hand, "consistency", "the consistency model")
    teacher_path = hand_model(teacher_path, cfg.hand, "teacher", "the teacher")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    objs = demo_objects(list(cfg.objects) if cfg.objects else None)
    nets = {"cm": GraspModel.from_pretrained(cm_path), "teacher": GraspModel.from_pretrained(teacher_path)}
    hand = load_hand(n_surface=512, hand=cfg.hand)
    pipelines = cfg.pipelines()
    samplers = {name: GraspSampler(nets[model], config, hand=hand) for name, model, config in pipelines}
    default = cfg.sampling().label("CM")  # the grasp command's output, as a user gets it: the 3D views
    rows, views = [], []
    t_start = time.perf_counter()
    for name, _, config in pipelines:  # warm-up: the timed calls below are steady-state
        samplers[name].sample(objs[0], 2, steps=min(config.steps, 2), seed=cfg.seed)
    # quality and speed from the same calls: each pipeline's time is the sampler's own, for the grasps judged
    timed = objs[: max(1, cfg.teacher_objects)]  # the objects every pipeline runs on (the speed table's)
    for k, obj in enumerate(progress(objs, desc="generate + judge", unit="obj")):
        for name, model, _ in pipelines:
            if model == "teacher" and k >= len(timed):
                continue
            smp = samplers[name]
            smp.objects([obj])  # conditioning once per object, outside the timed call
            res = smp.sample(obj, cfg.grasps, seed=cfg.seed)
            ev = _judge(obj, res.poses, cfg.workers, cfg.hand)
            rows.append(
                {
                    "object": obj.name,
                    "pipeline": name,
                    "suc6": float(ev.suc6.mean()),
                    "suc1": float(ev.suc1.mean()),
                    "pen_mm": float(ev.pen_mm.mean()),
                    "time_s": res.seconds,
                }
            )
            if name == default:
                views.append((obj, res.poses, ev))
    # speed: the quality table's pipelines, timed by the calls whose grasps it reports, on the objects all ran on
    names = {o.name for o in timed}
    speed = [
        {
            "method": name,
            "time_s": sum(r["time_s"] for r in rows if r["pipeline"] == name and r["object"] in names) / len(names),
            "objects": sorted(names),
        }
        for name, _, _ in pipelines
    ]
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
        "hand": cfg.hand,
        "config": cfg.__dict__,
        "default": default,
        "results": rows,
        "speed": speed,
        "evolution": {"object": evo_obj.name, "rounds": evo},
        "seconds": time.perf_counter() - t_start,
        "models": {"consistency": str(cm_path), "teacher": str(teacher_path)},
    }
    write_json(out / "summary.json", summary)
    return write_report(out, summary, views)


__all__ = ["DemoConfig", "best_and_worst", "run_demo"]
