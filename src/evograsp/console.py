"""Terminal output shared by the commands: progress bars (stderr) and result tables (stdout)."""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence

from tqdm.auto import tqdm

from evograsp.jsonio import write_json

__all__ = ["format_table", "print_table", "progress", "write_json"]


def progress(iterable: Iterable | None = None, desc: str = "", total: int | None = None, unit: str = "it", **kw):
    """A tqdm bar on stderr; ``EVOGRASP_NO_PROGRESS=1`` turns bars off (e.g. in logs)."""
    disable = os.environ.get("EVOGRASP_NO_PROGRESS") == "1"
    return tqdm(iterable, desc=desc, total=total, unit=unit, disable=disable, dynamic_ncols=True, leave=False, **kw)


def _fmt(v) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return "–"
        return f"{v:.3f}" if abs(v) < 1000 else f"{v:.0f}"
    return str(v)


def format_table(columns: Sequence[str], rows: Sequence[Sequence], title: str = "") -> str:
    """A plain-text (markdown-compatible) table."""
    cells = [[_fmt(v) for v in r] for r in rows]
    widths = [max([len(c)] + [len(r[i]) for r in cells]) for i, c in enumerate(columns)]

    def line(vals):
        return "| " + " | ".join(v.ljust(w) for v, w in zip(vals, widths)) + " |"

    out = [title] if title else []
    out += [line(columns), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    out += [line(r) for r in cells]
    return "\n".join(out)


def print_table(columns: Sequence[str], rows: Sequence[Sequence], title: str = "") -> None:
    print(format_table(columns, rows, title))
