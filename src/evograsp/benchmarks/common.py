"""Shared pieces of the benchmarks: object sets, timing, result files, markdown tables."""

from __future__ import annotations

import platform
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from evograsp.console import format_table, write_json
from evograsp.data import load_dataset
from evograsp.errors import InputError
from evograsp.objects import GraspObject, load_object
from evograsp.paths import find_data


def multidex_root(root: str | Path | None = None) -> Path:
    if root is not None:
        return Path(root)
    found = find_data("MultiDex_UR")
    if found is None:
        raise InputError("the benchmarks need MultiDex_UR: pass --root or set EVOGRASP_DATA")
    return found


def multidex_test_objects(root: str | Path | None = None, limit: int | None = None) -> list[GraspObject]:
    """The MultiDex test objects (the official 10), loaded."""
    refs = load_dataset("multidex", multidex_root(root), split="test", limit=1).objects
    return [load_object(r.mesh, r.scale, name=r.name) for r in refs[:limit]]


def machine() -> dict:
    import mujoco

    import evograsp

    return {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "mujoco": mujoco.__version__,
        "evograsp": evograsp.__version__,
        "cpu": platform.processor() or platform.machine(),
        "threads": torch.get_num_threads(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }


@dataclass
class Table:
    title: str
    columns: list[str]
    rows: list[list]

    def markdown(self) -> str:
        return format_table(self.columns, self.rows, title=f"### {self.title}\n")


def portable(value):
    """``value`` with every absolute path in it made machine-independent, so committed results name no
    machine: relative to the current directory when inside it, ``<data>/…`` under a data root,
    ``evograsp/…`` inside the installed package (the shipped models), else the last two parts."""
    if isinstance(value, dict):
        return {k: portable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [portable(v) for v in value]
    if not (isinstance(value, str) and value.startswith("/")):
        return value
    import evograsp
    from evograsp.paths import data_roots

    path = Path(value)
    bases = [(Path.cwd(), ""), *((r, "<data>/") for r in data_roots()), (Path(evograsp.__file__).parent, "evograsp/")]
    for base, prefix in bases:
        try:
            return prefix + str(path.resolve().relative_to(base.resolve()))
        except ValueError:
            continue
    return "/".join(path.parts[-2:])


def result_name(name: str, hand: str) -> str:
    """A benchmark's file name for a hand: ``name`` for the ShadowHand (the name the results had before
    there were hands), ``<name>_<hand>`` for another, so that one folder holds every hand's runs side by side."""
    from evograsp.hand.registry import DEFAULT_HAND

    return {DEFAULT_HAND: name}.get(hand, f"{name}_{hand}")  # the default hand's names predate the others


def save_result(out_dir: Path, name: str, data: dict, tables: list[Table]) -> Path:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / f"{name}.json", portable(data))
    (out_dir / f"{name}.md").write_text("\n\n".join(t.markdown() for t in tables) + "\n")
    return out_dir / f"{name}.json"


def models_hand(*models) -> str:
    """The hand whose grasps the models (folders, or None for one a benchmark goes without) make: a
    benchmark compares models of one hand, so models of several are refused (one line)."""
    from evograsp.evolution.hands import model_hand

    hands = {str(m): model_hand(m).name for m in models if m is not None}
    if len(set(hands.values())) > 1:
        shown = ", ".join(f"{m} ({h})" for m, h in hands.items())
        raise InputError(f"a benchmark compares the models of one hand, got {shown}: pass one hand's models")
    if not hands:
        raise InputError("a benchmark needs at least one model")
    return next(iter(hands.values()))


def protocol_version(protocol=None) -> str:
    """The version string a benchmark records: ``protocol``'s, or the default protocol's."""
    from evograsp.sim import get_protocol

    return get_protocol(protocol).version
