"""Where evograsp keeps its cache and how it finds optional data roots.

Nothing here is hard-wired to a machine: the cache lives under ``$EVOGRASP_CACHE`` (default
``~/.cache/evograsp``) and data roots come from ``$EVOGRASP_DATA`` or from paths the user passes.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def cache_dir(sub: str = "") -> Path:
    """The cache folder (created on demand), optionally a named sub-folder of it."""
    root = Path(os.environ.get("EVOGRASP_CACHE", Path.home() / ".cache" / "evograsp"))
    path = root / sub if sub else root
    path.mkdir(parents=True, exist_ok=True)
    return path


def data_roots() -> list[Path]:
    """The data roots of ``$EVOGRASP_DATA`` (``os.pathsep``-separated) that exist, in order.

    Nothing else: no folder relative to the current directory is searched, so what a command finds
    does not depend on where it is started from (``--root`` or ``EVOGRASP_DATA`` say where the data is).
    """
    seen, out = set(), []
    for part in os.environ.get("EVOGRASP_DATA", "").split(os.pathsep):
        if not part:
            continue
        r = Path(part).resolve()
        if r.is_dir() and r not in seen:
            seen.add(r)
            out.append(r)
    return out


def find_data(name: str) -> Path | None:
    """First ``<root>/<name>`` that exists among :func:`data_roots`."""
    for root in data_roots():
        if (root / name).exists():
            return root / name
    return None


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old file or the whole new one, never half."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))
