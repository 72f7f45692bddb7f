"""Where evograsp keeps its cache and how it finds optional data roots.

Nothing here is hard-wired to a machine: the cache lives under ``$EVOGRASP_CACHE`` (default
``~/.cache/evograsp``) and data roots come from ``$EVOGRASP_DATA`` or from paths the user passes.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import tempfile
import threading
from pathlib import Path

from evograsp.errors import InputError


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


_UMASK_LOCK = threading.Lock()


def _umask() -> int:
    with _UMASK_LOCK:  # reading the umask means setting it: keep other threads from seeing the 0
        mask = os.umask(0)
        os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old file or the whole new one, never half.

    The file gets the permissions a plain ``open`` would give it (0666 less the umask), not the
    private 0600 of a temporary file, so colleagues sharing a results folder can read it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o666 & ~_umask())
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


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and not p.is_symlink() and p != p.parent:
        p = p.parent
    return p


def check_writable(path: str | os.PathLike, what: str = "output", *, folder: bool = False) -> Path:
    """``path`` if it can be written (a file, or with ``folder`` a folder), checked before any work
    starts so that an output that cannot be written is refused in one line rather than after minutes
    of computing; creates nothing. An :class:`InputError` names the path and what to do."""
    path = Path(path)
    hint = "choose another path or fix its permissions"
    if path.exists():
        if folder and not path.is_dir():
            raise InputError(f"{what} {path}: exists and is not a folder; {hint}")
        if not folder and path.is_dir():
            raise InputError(f"{what} {path}: is a folder, a file path is needed; {hint}")
        target = path if folder else path.parent
        if not os.access(target, os.W_OK | os.X_OK) or (not folder and not os.access(path, os.W_OK)):
            raise InputError(f"{what} {path}: not writable; {hint}")
        return path
    base = _nearest_existing(path.parent if path.parent != path else path)
    if not base.is_dir():
        raise InputError(f"{what} {path}: {base} is a file, so nothing can be created under it; {hint}")
    if not os.access(base, os.W_OK | os.X_OK):
        raise InputError(f"{what} {path}: cannot create it, {base} is not writable; {hint}")
    return path


LOCK_NAME = ".lock"
_HELD: dict[Path, list] = {}  # folder → [fd, holders] of the locks this process holds
_HELD_LOCK = threading.Lock()


class FolderLock:
    """``<folder>/.lock``, held while a process works in a run folder: a second process is refused
    with an :class:`InputError` naming the holder's pid. The lock is the kernel's (``flock``), released
    when its holder exits however it ends, so a lock left by a killed process is simply taken over.
    Within one process the lock is shared (a run reopened after it finished, as tests do)."""

    def __init__(self, folder: str | os.PathLike, what: str = "run folder"):
        self.folder, self.what, self.held = Path(folder).resolve(), what, False

    def acquire(self) -> FolderLock:
        if self.held:
            return self
        with _HELD_LOCK:
            entry = _HELD.get(self.folder)
            if entry is None:
                self.folder.mkdir(parents=True, exist_ok=True)
                fd = os.open(self.folder / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o666)
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError as e:
                    holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
                    os.close(fd)
                    if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                        raise
                    raise InputError(
                        f"{self.what} {self.folder} is in use by another evograsp process (pid {holder}): "
                        "wait for it to finish, stop it, or choose another --out"
                    ) from None
                os.ftruncate(fd, 0)
                os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
                entry = _HELD[self.folder] = [fd, 0]
            entry[1] += 1
        self.held = True
        return self

    def release(self) -> None:
        if not self.held:
            return
        self.held = False
        with _HELD_LOCK:
            entry = _HELD[self.folder]
            entry[1] -= 1
            if entry[1] == 0:
                del _HELD[self.folder]
                os.close(entry[0])  # closing releases the flock

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()

    def __del__(self):
        # at interpreter shutdown the module's globals may be gone: the kernel releases the flock anyway
        with contextlib.suppress(Exception):
            self.release()


def folder_lock(folder: str | os.PathLike, what: str = "run folder") -> FolderLock:
    """A :class:`FolderLock` on ``folder``, to use as ``with folder_lock(out): …``."""
    return FolderLock(folder, what)
