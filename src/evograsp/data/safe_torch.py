"""Loading ``torch.save`` files without unpickling arbitrary objects."""

from __future__ import annotations

import pickle
from pathlib import Path

import torch

from evograsp.errors import InputError


def load_pt(path: str | Path):
    """``torch.load(weights_only=True)``: tensors, containers and primitive types only.

    A file that holds any other object (the classic pickle exploit vector) is refused with one line.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"file not found: {path}")
    with open(path, "rb") as f:
        head = f.read(4)
    if not (head == b"PK\x03\x04" or head[:1] == b"\x80"):  # torch's zip archive or a legacy pickle
        raise InputError(f"{path}: not a readable torch file (not a torch.save archive)")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        raise InputError(
            f"{path}: refused to load: it holds objects other than tensors and plain data ({_reason(e)[:160]})"
        ) from None
    except (RuntimeError, EOFError, OSError, ValueError) as e:
        raise InputError(f"{path}: not a readable torch file: {str(e).splitlines()[0][:160]}") from None


def _reason(e: Exception) -> str:
    """The informative line of torch's multi-paragraph weights-only error (e.g. the refused global)."""
    lines = [line.strip() for line in str(e).splitlines() if line.strip()]
    for line in lines:
        if "GLOBAL" in line or line.startswith("Unsupported"):
            return line
    return lines[0] if lines else "disallowed content"
