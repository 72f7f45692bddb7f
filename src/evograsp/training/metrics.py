"""The training metrics log (JSONL, one record per logged step) and its loss-curve plot."""

from __future__ import annotations

import json
from pathlib import Path

from evograsp.jsonio import append_jsonl, read_jsonl
from evograsp.plotting import pyplot, save_figure


class MetricsLog:
    def __init__(self, path: Path, truncate_after: int | None = None):
        self.path = Path(path)
        if truncate_after is not None and self.path.exists():
            # a killed run may have logged past its last checkpoint: drop those records
            lines = self.path.read_text().splitlines()
            keep = [line for line in lines if line.strip() and json.loads(line)["step"] <= truncate_after]
            self.path.write_text("".join(k + "\n" for k in keep))

    def write(self, record: dict) -> None:
        append_jsonl(self.path, record)

    def records(self) -> list[dict]:
        return read_jsonl(self.path)

    def plot(self, out: Path) -> Path | None:
        recs = self.records()
        if not recs:
            return None
        plt = pyplot()
        keys = [k for k in ("loss", "loss_noise", "loss_consistency", "loss_physics") if k in recs[-1]]
        fig, ax = plt.subplots(figsize=(7, 4))
        steps = [r["step"] for r in recs]
        for k in keys:
            ax.plot(steps, [r[k] for r in recs], label=k)
        ax.set_yscale("log")
        ax.set_xlabel("step")
        ax.legend()
        ax.grid(alpha=0.3)
        return save_figure(fig, out)
