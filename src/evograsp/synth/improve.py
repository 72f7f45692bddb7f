"""Self-improvement rounds: the data engine and training in a loop (evolution at dataset scale).

Round r (1-based) in ``<out>/round<r>/``:

1. ``synth/``   grasps for the round's objects, proposed by the previous round's consistency model
   (round 1: the starting model), judged, the successes kept (:func:`~evograsp.synth.engine.synthesize`);
2. ``teacher/`` the previous teacher finetuned on the dataset plus every round's kept grasps so far;
3. ``cm/``      the consistency model distilled from that teacher, starting from the previous one;
4. ``eval/``    the caller's evaluation of the new models (the command uses the generalization
   benchmark), read back into ``curve.json`` beside round 0, the starting models' evaluation.

Round 1 synthesises on the given meshes and the first ``procedural_first`` procedural training
objects; every later round on ``procedural_per_round`` new ones (the next indices), so each round
brings objects the model has not been trained on. Every stage resumes: the engine per object, the
trainings from their checkpoints, a finished evaluation is read back, not rerun.

Every round is of one hand (``hand``): the models, the synthesised grasps and the dataset trained on
beside them are that hand's (the starting models default to its shipped ones).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from evograsp.errors import InputError
from evograsp.hand.registry import DEFAULT_HAND
from evograsp.jsonio import JsonConfig, read_json, write_json
from evograsp.resumable import ResumableFolder
from evograsp.sim.protocol import DEFAULT_PROTOCOL
from evograsp.synth.engine import GRASPS_FILE, SynthConfig, synthesize
from evograsp.synth.sources import SynthObject, procedural_objects

#: an evaluation: (consistency model folder, teacher model folder, output folder) → result dict
Evaluate = Callable[[str, str, Path], dict]
#: the settings of a run folder's rounds
CONFIG_FILE = "improve_config.json"


@dataclass(frozen=True)
class ImproveConfig(JsonConfig):
    rounds: int = 3
    #: grasps proposed per object (model proposer)
    num: int = 48
    procedural_first: int = 200
    procedural_per_round: int = 100
    teacher_steps: int = 1000
    distill_steps: int = 1000
    teacher_lr: float = 2e-4
    distill_lr: float = 5e-5
    #: the dataset trained on beside the synthesised grasps (``evograsp.data.load_dataset`` format)
    data_format: str = "multidex"
    data_root: str = ""
    split: str = "train"
    seed: int = 0
    #: the hand of every round (a registry name): its models, its synthesised grasps, its dataset
    hand: str = DEFAULT_HAND

    def __post_init__(self):
        from evograsp.hand.registry import get_hand

        get_hand(self.hand)  # an unknown hand is one line, before anything is written
        if self.rounds < 1 or self.num < 1 or self.teacher_steps < 1 or self.distill_steps < 1:
            raise InputError("--rounds, --num and the training steps must be at least 1")
        if self.procedural_first < 0 or self.procedural_per_round < 0:
            raise InputError("procedural object counts must be non-negative")


def round_objects(cfg: ImproveConfig, r: int, meshes: list[SynthObject], mesh_dir: Path) -> list[SynthObject]:
    """The objects of round ``r``: the meshes and the first procedural ones in round 1, new ones after."""
    if r == 1:
        return list(meshes) + procedural_objects("train", cfg.procedural_first, mesh_dir)
    start = cfg.procedural_first + (r - 2) * cfg.procedural_per_round
    return procedural_objects("train", cfg.procedural_per_round, mesh_dir, start)


def _train(stage: str, cfg: ImproveConfig, out: Path, extra: list[str], init: str, teacher: str = "") -> str:
    from evograsp.training import PhysicsWeights, TrainConfig, Trainer

    done = out / "done.json"
    if done.exists():
        return str(out / "model")
    common = dict(
        data_format=cfg.data_format,
        data_root=cfg.data_root,
        split=cfg.split,
        out=str(out),
        extra_data=tuple(extra),
        init=init,
        seed=cfg.seed,
        checkpoint_every=250,
        hand=cfg.hand,
    )
    if stage == "teacher":
        tc = TrainConfig(stage="teacher", steps=cfg.teacher_steps, lr=cfg.teacher_lr, warmup=100, **common)
    else:
        tc = TrainConfig(
            stage="distill",
            teacher=teacher,
            steps=cfg.distill_steps,
            lr=cfg.distill_lr,
            warmup=100,
            physics=PhysicsWeights().scaled(0.1),
            **common,
        )
    return str(Trainer(tc).train(resume=True))


def self_improve(
    out: str | Path,
    cfg: ImproveConfig,
    teacher: str | None = None,
    cm: str | None = None,
    meshes: list[SynthObject] = (),
    evaluate: Evaluate | None = None,
    workers: int | None = None,
    backend: str = "process",
) -> dict:
    """Run (or resume) the rounds from ``teacher`` and ``cm`` (model folders of ``cfg.hand``; None: that
    hand's shipped ones); returns the curve (also written to ``<out>/curve.json``). A starting model of
    another hand is one line, before anything is written."""
    from evograsp.models.config import ModelConfig
    from evograsp.models.grasp_model import CONFIG_NAME
    from evograsp.models.shipped import shipped_model_path
    from evograsp.sampling import check_model_hand

    synth_model = cm or ""  # the engine's name for the shipped model
    teacher = str(teacher or shipped_model_path("teacher", hand=cfg.hand))
    cm = str(cm or shipped_model_path("consistency", hand=cfg.hand))
    for what, path in (("--teacher", teacher), ("--cm", cm)):
        if not (Path(path) / CONFIG_NAME).is_file():
            raise InputError(f"{what} {path} is not a model folder (needs {CONFIG_NAME})")
        check_model_hand(ModelConfig.load(Path(path) / CONFIG_NAME), cfg.hand, f"{what} {path}")
    # more (or fewer) rounds continue the same run; any other setting would mix two runs
    folder = ResumableFolder(
        out,
        CONFIG_FILE,
        holds="self-improvement rounds",
        hint="use another --out",
        ignore=("rounds",),
        read=lambda stored: ImproveConfig.from_dict(stored).to_dict(),
        lock_what="self-improvement folder",
    )
    folder.check_settings(cfg.to_dict())
    with folder:  # two processes never run rounds into one folder
        return _rounds(folder, cfg, teacher, cm, synth_model, meshes, evaluate, workers, backend)


def _rounds(
    folder: ResumableFolder, cfg, teacher: str, cm: str, synth_model: str, meshes, evaluate, workers, backend
) -> dict:
    out = folder.path
    folder.write_settings(cfg.to_dict())
    curve = [_evaluated(evaluate, cm, teacher, out / "round0" / "eval", 0)]
    kept_files: list[str] = []
    for r in range(1, cfg.rounds + 1):
        rd = out / f"round{r}"
        synth_cfg = SynthConfig(
            num=cfg.num,
            model=cm if r > 1 else synth_model,
            protocol=DEFAULT_PROTOCOL.version,
            seed=cfg.seed + r - 1,
            hand=cfg.hand,
        )
        objs = round_objects(cfg, r, list(meshes), out / "meshes")
        res = synthesize(objs, rd / "synth", synth_cfg, workers=workers, backend=backend)
        if (rd / "synth" / GRASPS_FILE).exists():
            kept_files.append(str(rd / "synth" / GRASPS_FILE))
        teacher = _train("teacher", cfg, rd / "teacher", kept_files, teacher)
        cm = _train("distill", cfg, rd / "cm", kept_files, cm, teacher=teacher)
        point = _evaluated(evaluate, cm, teacher, rd / "eval", r)
        point["synth"] = {k: res.summary[k] for k in ("objects", "kept", "proposers", "kept_per_cpu_s")}
        curve.append(point)
        write_json(out / "curve.json", {"config": cfg.to_dict(), "rounds": curve})
    write_json(out / "curve.json", {"config": cfg.to_dict(), "rounds": curve})
    return {"config": cfg.to_dict(), "rounds": curve}


def _evaluated(evaluate: Evaluate | None, cm: str, teacher: str, out: Path, r: int) -> dict:
    point = {"round": r, "cm": cm, "teacher": teacher}
    if evaluate is None:
        return point
    done = out / "result.json"
    if not done.exists():
        write_json(done, evaluate(cm, teacher, out))
    point["eval"] = read_json(done)
    return point
