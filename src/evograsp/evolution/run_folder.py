"""The files of one evolution run, a folder that resumes only with its own settings (:mod:`evograsp.resumable`).

``<out>/evolve_config.json`` — the settings the run was started with (more rounds may be asked for);
``<out>/evolve.jsonl`` — one record per round (round 0: the starting model's held-out evaluation);
``<out>/rounds/round_XXX/`` — per finished round: the adapter (peft format), the optimiser state, the
labelled batch (``batch.safetensors``, replayed by later rounds), the round's record and the loop state
(``state.json``, written last: a round without it was killed and is redone).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import torch

from evograsp.errors import InputError
from evograsp.evolution.batch import Batch
from evograsp.jsonio import append_jsonl, dumps, read_json, read_jsonl
from evograsp.paths import atomic_write_text
from evograsp.resumable import ResumableFolder

SETTINGS = "evolve_config.json"
LOG = "evolve.jsonl"


def read_log(path: str | Path) -> list[dict]:
    """The records of an ``evolve.jsonl`` (none if it does not exist)."""
    return read_jsonl(path)


def round_path(run_dir: str | Path, r: int) -> Path:
    """The folder of round ``r`` of the run in ``run_dir``."""
    return Path(run_dir) / "rounds" / f"round_{r:03d}"


class RunFolder(ResumableFolder):
    """An evolution run's folder: resumed only with the settings it was started with (more rounds
    allowed), otherwise the rounds already here would silently mix into a run of another configuration."""

    def __init__(self, path: str | Path):
        super().__init__(path, SETTINGS, holds="a run", ignore=("rounds",))
        self.log = self.path / LOG

    def damaged(self, where: Path, e: Exception) -> InputError:
        """The one-line error for resume state that cannot be read."""
        detail = " ".join(str(e).split())[:160]
        return InputError(
            f"{where}: this run's saved round is damaged ({type(e).__name__}: {detail}); delete that round "
            f"folder to redo the round, or start over with another --out"
        )

    def reconcile_log(self) -> None:
        """Append the record of every finished round the log lacks: a kill between a round's rename
        and its log append leaves the round on disk and its record in ``record.json`` only."""
        rounds = self.path / "rounds"
        if not rounds.is_dir():
            return
        logged = {rec.get("round") for rec in self.read_log()}
        for state in sorted(rounds.glob("round_*/state.json")):
            rec_file = state.parent / "record.json"
            if not rec_file.is_file():
                continue
            record = read_json(rec_file)
            if record.get("round") not in logged:
                append_jsonl(self.log, record)
                logged.add(record.get("round"))

    def round_dir(self, r: int) -> Path:
        return round_path(self.path, r)

    def last_round(self) -> Path | None:
        """The folder of the last finished round, if any."""
        rounds = self.path / "rounds"
        done = sorted(rounds.glob("round_*/state.json")) if rounds.is_dir() else []
        return done[-1].parent if done else None

    def started(self) -> bool:
        """Whether a run is here: a finished round, or only round 0's evaluation in the log."""
        return self.last_round() is not None or self.log.is_file()

    def replayed(self, r: int, replay: int, steps: int) -> list[Batch]:
        """The labelled batches of the ``replay`` rounds before r saved here (same K only)."""
        out = []
        for q in range(max(1, r - replay), r):
            f = self.round_dir(q) / "batch.safetensors"
            if f.is_file():
                b = Batch.load(f)
                if len(b.timesteps) == steps:
                    out.append(b)
        return out

    def save_round(
        self, r: int, model, optimizer: torch.optim.Optimizer, record: dict, state: dict, batch: Batch
    ) -> None:
        """Round r's folder, complete or not at all (written aside, then renamed), and its log record."""
        d = self.round_dir(r)
        tmp = d.with_name(d.name + ".tmp")
        model.save(tmp / "adapter", {"round": r})
        batch.save(tmp / "batch.safetensors")
        torch.save(optimizer.state_dict(), tmp / "optimizer.pt")
        atomic_write_text(tmp / "record.json", dumps(record, indent=2) + "\n")
        atomic_write_text(tmp / "state.json", dumps(state) + "\n")  # written last: marks the round done
        if d.exists():
            shutil.rmtree(d)
        tmp.rename(d)
        self.append_log(record)

    def append_log(self, record: dict) -> None:
        """Append a round's record unless the log has it already (a resumed run redoing the append
        after a kill): each round is in the log exactly once."""
        if any(rec.get("round") == record.get("round") for rec in self.read_log()):
            return
        append_jsonl(self.log, record)

    def read_log(self) -> list[dict]:
        return read_log(self.log)
