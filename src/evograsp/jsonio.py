"""JSON files, read and written one way: settings and results (``read_json`` / ``write_json``: atomic,
NaN as null, an unreadable file is an :class:`~evograsp.errors.InputError`), logs (JSON lines), and the
``save`` / ``load`` of the frozen-dataclass configs (:class:`JsonConfig`)."""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path
from typing import Any, Self

from evograsp.errors import InputError
from evograsp.paths import atomic_write_text


def _finite(x):
    if isinstance(x, float) and (math.isnan(x) or math.isinf(x)):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def write_json(path: str | os.PathLike, data) -> None:
    """Write JSON atomically, indented (NaN and infinities written as null)."""
    atomic_write_text(path, json.dumps(_finite(data), indent=2) + "\n")


def read_json(path: str | os.PathLike) -> Any:
    """The JSON in ``path``; a file that is not JSON is an :class:`InputError` naming it."""
    try:
        return json.loads(Path(path).read_text())
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: not valid JSON ({e})") from None


def read_jsonl(path: str | os.PathLike) -> list[dict]:
    """The records of a JSON-lines log, one a line (none if the file does not exist)."""
    path = Path(path)
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def append_jsonl(path: str | os.PathLike, record: dict) -> None:
    """Append one record to a JSON-lines log."""
    with open(path, "a") as f:
        f.write(json.dumps(record) + "\n")


class JsonConfig:
    """``to_dict`` / ``save`` / ``load`` of a frozen dataclass config whose class reads itself back with
    ``from_dict`` (where it checks the fields)."""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def save(self, path: str | os.PathLike) -> None:
        write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike) -> Self:
        return cls.from_dict(read_json(path))

    @classmethod
    def from_dict(cls, d: dict) -> Self:
        """A flat config from its dict: an unknown key is an :class:`InputError` (a nested config
        overrides this to rebuild its parts)."""
        unknown = sorted(set(d) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise InputError(f"{cls.__name__}: unknown settings {', '.join(unknown)}")
        return cls(**d)
