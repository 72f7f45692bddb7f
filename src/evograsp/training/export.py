"""Export a trained model for shipping: fp16 weights + a model card written from the run's own logs."""

from __future__ import annotations

import json
from pathlib import Path

import torch

from evograsp.models import GraspModel
from evograsp.paths import atomic_write_text


def run_summary(run: Path) -> dict:
    cfg = json.loads((run / "train_config.json").read_text())
    recs = [json.loads(l) for l in (run / "metrics.jsonl").read_text().splitlines() if l.strip()]
    # each record's rate covers the steps since the previous record
    steps = [0] + [r["step"] for r in recs]
    seconds = sum((steps[i + 1] - steps[i]) / r["steps_per_s"] for i, r in enumerate(recs) if r.get("steps_per_s"))
    last = recs[-1] if recs else {}
    return {"config": cfg, "steps": last.get("step", 0), "final": {k: v for k, v in last.items() if k.startswith("loss")},
            "train_seconds": seconds}  # fmt: skip


def export_model(run: str | Path, out: str | Path, command: str, notes: str = "", fp16: bool = True) -> Path:
    run, out = Path(run), Path(out)
    model = GraspModel.from_pretrained(run / "model")
    model.save_pretrained(out, dtype=torch.float16 if fp16 else torch.float32)
    s = run_summary(run)
    cfg = s["config"]
    size = (out / "model.safetensors").stat().st_size / 1e6
    card = f"""# evograsp {model.config.kind} model

- **Kind**: {model.config.kind} ({model.num_parameters() / 1e6:.2f} M parameters, {'fp16' if fp16 else 'fp32'} storage, {size:.1f} MB)
- **Data**: {cfg['data_format']} `{cfg['split']}` split ({Path(cfg['data_root']).name}); SO(3) augmentation: {cfg['augment']};
  pose noise σ = {cfg['pose_noise']}
- **Training**: {s['steps']} steps of {cfg['objects_per_batch']} objects × {cfg['grasps_per_object']} grasps, lr {cfg['lr']}
  (cosine), physics weights SPF {cfg['physics']['spf']:g} / ERF {cfg['physics']['erf']:g} / SRF {cfg['physics']['srf']:g}
  {'' if cfg['stage'] == 'teacher' else f"; distilled from `{Path(cfg['teacher']).parent.name}` (EMA {cfg['ema_decay']}, teacher solver t → t−{cfg['skip']})"}
- **Wall time**: {s['train_seconds'] / 3600:.2f} h on 2 CPU cores (one thread; another training job ran beside it)
- **Final losses**: {', '.join(f'{k} {v:.4g}' for k, v in s['final'].items())}
- **Command**: `{command}`

Loss curve and metrics: see `docs/RESULTS.md` and the benchmark JSON under `bench/results/`.
{notes}
"""
    atomic_write_text(out / "MODEL_CARD.md", card)
    return out
