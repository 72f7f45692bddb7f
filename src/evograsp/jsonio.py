"""JSON files, read and written one way: settings and results (``read_json`` / ``write_json``: atomic,
an unreadable file is an :class:`~evograsp.errors.InputError`), logs (JSON lines), and the
``save`` / ``load`` of the frozen-dataclass configs (:class:`JsonConfig`).

Everything written is strict JSON (:func:`dumps`): NaN and the infinities, which strict parsers refuse,
are written as ``null``."""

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


def dumps(data, **kwargs) -> str:
    """Strict JSON text of ``data``: NaN and infinities (also inside lists and dicts) become null."""
    return json.dumps(_finite(data), allow_nan=False, **kwargs)


def write_json(path: str | os.PathLike, data) -> None:
    """Write JSON atomically, indented (NaN and infinities written as null)."""
    atomic_write_text(path, dumps(data, indent=2) + "\n")


def read_json(path: str | os.PathLike) -> Any:
    """The JSON in ``path``; a file that is not JSON is an :class:`InputError` naming it."""
    try:
        return json.loads(Path(path).read_text())
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: not valid JSON ({e})") from None


def read_jsonl(path: str | os.PathLike) -> list[dict]:
    """The records of a JSON-lines log, one a line (none if the file does not exist).

    A last line without its newline is a record whose append was cut short (a kill, a full disk):
    it was never complete, so it is left out. Any other line that is not JSON is an
    :class:`InputError` naming the file and line."""
    path = Path(path)
    if not path.exists():
        return []
    text = path.read_text()
    lines = text.split("\n")
    torn = lines.pop()  # "" when the file ends with its newline
    out = []
    for k, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError as e:
            raise InputError(
                f"{path}: line {k} is not valid JSON ({e}); repair or delete that line (or start over with a new --out)"
            ) from None
    del torn
    return out


def append_jsonl(path: str | os.PathLike, record: dict) -> None:
    """Append one record to a JSON-lines log, strict JSON on one line. A torn last line (see
    :func:`read_jsonl`) is cut away first, so the new record starts a line of its own."""
    path = Path(path)
    line = dumps(record) + "\n"
    with open(path, "a+b") as f:
        size = f.seek(0, os.SEEK_END)
        if size:
            f.seek(max(0, size - 65536))
            tail = f.read()
            if not tail.endswith(b"\n"):
                cut = tail.rfind(b"\n")
                f.truncate(size - len(tail) + cut + 1 if cut >= 0 else (0 if size <= 65536 else size))
        f.write(line.encode())
        f.flush()
        os.fsync(f.fileno())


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
