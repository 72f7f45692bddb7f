"""One round's labelled trajectories, as finetuning reads them and as a run folder keeps them for replay."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch


@dataclass
class Batch:
    """One round's labelled trajectories: ``trajectory`` (K + 1, N, D), ``obj_index`` (N,), ``labels`` (N,);
    ``judged`` (N, D): the poses the labels were given to, in model space (the projected final samples;
    None in batches saved before 2026-12-17, whose judged poses were not kept)."""

    trajectory: torch.Tensor
    obj_index: torch.Tensor
    labels: torch.Tensor
    timesteps: list[int]
    judged: torch.Tensor | None = None

    def final(self, judged: bool) -> torch.Tensor:
        """The final grasps (N, D) in model space: the judged poses when asked and kept, else the sample's."""
        return self.judged if judged and self.judged is not None else self.trajectory[-1]

    def save(self, path: Path) -> None:
        from safetensors.torch import save_file

        path.parent.mkdir(parents=True, exist_ok=True)
        save_file(
            {
                "trajectory": self.trajectory.contiguous(),
                "obj_index": self.obj_index.contiguous(),
                "labels": self.labels.contiguous(),
                "timesteps": torch.tensor(self.timesteps),
                **({"judged": self.judged.contiguous()} if self.judged is not None else {}),
            },
            str(path),
        )

    @staticmethod
    def load(path: Path) -> Batch:
        from safetensors.torch import load_file

        t = load_file(str(path))
        return Batch(t["trajectory"], t["obj_index"], t["labels"], t["timesteps"].tolist(), t.get("judged"))
