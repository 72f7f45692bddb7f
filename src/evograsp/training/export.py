"""Export a trained model for shipping: fp16 weights + a model card written from the run's own logs."""

from __future__ import annotations

from pathlib import Path

import torch

from evograsp.data.format import GraspSet
from evograsp.jsonio import read_json, read_jsonl
from evograsp.models import GraspModel
from evograsp.paths import atomic_write_text


def train_seconds(recs: list[dict]) -> float:
    """The training time a metrics log records: each record's rate covers the steps since the previous
    record (a polishing's rounds number their steps one after another)."""
    steps = [0] + [r["step"] for r in recs]
    return sum((steps[i + 1] - steps[i]) / r["steps_per_s"] for i, r in enumerate(recs) if r.get("steps_per_s"))


def run_summary(run: Path) -> dict:
    cfg = read_json(run / "train_config.json")
    recs = read_jsonl(run / "metrics.jsonl")
    last = recs[-1] if recs else {}
    return {
        "config": cfg,
        "steps": last.get("step", 0),
        "final": {k: v for k, v in last.items() if k.startswith("loss")},
        "train_seconds": train_seconds(recs),
    }


def export_model(run: str | Path, out: str | Path, command: str, notes: str = "", fp16: bool = True) -> Path:
    run, out = Path(run), Path(out)
    model = GraspModel.from_pretrained(run / "model")
    model.save_pretrained(out, dtype=torch.float16 if fp16 else torch.float32)
    if (run / "polish_config.json").is_file():
        atomic_write_text(out / "MODEL_CARD.md", _polish_card(run, out, model, command, notes, fp16))
        return out
    s = run_summary(run)
    cfg = s["config"]
    size = (out / "model.safetensors").stat().st_size / 1e6
    params, storage = model.num_parameters() / 1e6, "fp16" if fp16 else "fp32"
    phys = cfg["physics"]
    batch = f"{cfg['objects_per_batch']} objects × {cfg['grasps_per_object']} grasps"
    distilled = (
        ""
        if cfg["stage"] == "teacher"
        else f"; distilled from `{Path(cfg['teacher']).parent.name}` "
        f"(EMA {cfg['ema_decay']}, teacher solver t → t−{cfg['skip']})"
    )
    extra = ""
    for f in cfg.get("extra_data", []):
        g = GraspSet.load(f) if Path(f).is_file() else None
        what = f" ({len(g)} grasps, {len(g.objects)} objects)" if g is not None else ""
        extra += f"\n  + `{'/'.join(Path(f).parts[-3:])}`{what}"
    init = f"\n- **Started from**: `{'/'.join(Path(cfg['init']).parts[-3:])}`" if cfg.get("init") else ""
    if cfg.get("init_encoder"):
        init += f"\n- **Object encoder started from**: `{'/'.join(Path(cfg['init_encoder']).parts[-3:])}`"
    data = f"{cfg['data_format']} `{cfg['split']}` split ({Path(cfg['data_root']).name})"
    if cfg["data_format"] == "grasps":  # a grasp file (e.g. data synth's): its name, and its size if it is here
        g = GraspSet.load(cfg["data_root"]) if Path(cfg["data_root"]).is_file() else None
        data = f"`{'/'.join(Path(cfg['data_root']).parts[-2:])}`" + (
            f" ({len(g)} {g.hand} grasps, {len(g.objects)} objects)" if g is not None else ""
        )
    card = f"""# evograsp {model.config.kind} model

- **Hand**: {model.config.hand} ({model.config.denoiser.pose_dim} numbers a pose)
- **Kind**: {model.config.kind} ({params:.2f} M parameters, {storage} storage, {size:.1f} MB)
- **Data**: {data}; SO(3) augmentation: {cfg["augment"]};
  pose noise σ = {cfg["pose_noise"]}{extra}{init}
- **Training**: {s["steps"]} steps of {batch}, lr {cfg["lr"]}
  (cosine), physics weights SPF {phys["spf"]:g} / ERF {phys["erf"]:g} / SRF {phys["srf"]:g}
  {distilled}
- **Wall time**: {s["train_seconds"] / 3600:.2f} h on 2 CPU cores
- **Final losses**: {", ".join(f"{k} {v:.4g}" for k, v in s["final"].items())}
- **Command**: `{command}`

Loss curve and metrics: see `docs/RESULTS.md` and the benchmark JSON under `bench/results/`.
{notes}
"""
    atomic_write_text(out / "MODEL_CARD.md", card)
    return out


def _polish_card(run: Path, out: Path, model: GraspModel, command: str, notes: str, fp16: bool) -> str:
    """The model card of a polishing run (:mod:`evograsp.training.polish`): what it started from, and the
    rounds' draws and training."""
    cfg = read_json(run / "polish_config.json")
    recs = read_jsonl(run / "metrics.jsonl")
    seconds = train_seconds(recs)
    last = recs[-1] if recs else {}
    size = (out / "model.safetensors").stat().st_size / 1e6
    storage = f"{model.num_parameters() / 1e6:.2f} M parameters, {'fp16' if fp16 else 'fp32'} storage, {size:.1f} MB"
    data = f"{cfg['data_format']} `{cfg['split']}` split ({Path(cfg['data_root']).name})"
    if cfg["data_format"] == "grasps":
        data = f"the objects of `{'/'.join(Path(cfg['data_root']).parts[-2:])}`"
    counts = ", ".join(str(s) for s in cfg["step_counts"])
    return f"""# evograsp {model.config.kind} model (polished)

- **Hand**: {model.config.hand} ({model.config.denoiser.pose_dim} numbers a pose)
- **Kind**: {model.config.kind} ({storage})
- **Started from**: `{"/".join(Path(cfg["model"]).parts[-3:])}`
- **Polishing** (`evograsp.training.polish`): {cfg["rounds"]} rounds on {data}; each round drew \
{cfg["draws"]} chains an object for each of {counts} steps with the default sampling, projected them as the \
default pipeline does, kept the best {cfg["keep"]:g} by the ranking, and trained the last step for \
{cfg["steps"]} steps of {cfg["objects_per_batch"]} objects × {cfg["grasps_per_object"]} (lr {cfg["lr"]}, cosine) \
to land on the projected samples' surface points
- **Wall time of the training** (the draws aside): {seconds / 3600:.2f} h on 2 CPU cores
- **Final losses**: {", ".join(f"{k} {v:.4g}" for k, v in last.items() if k.startswith("loss"))}
- **Command**: `{command}`

Metrics: see `docs/RESULTS.md` and the benchmark JSON under `bench/results/`.
{notes}
"""
