"""A run folder bound to its settings: the settings a run was started with are recorded in the folder,
and the run resumes there only with the same ones. Any other settings are refused (one
:class:`~evograsp.errors.InputError` naming what differs), so the work already in the folder never mixes
silently into a run of another configuration; the folder's :class:`~evograsp.paths.FolderLock` keeps a
second process out.

The evolution's run folders (``evolution.run_folder``), the data engine's and the self-improvement rounds'
(``synth``) are kept this way; each names its settings file, what the folder holds and what to do
when refused.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Collection, Mapping
from pathlib import Path
from typing import Any

from evograsp.errors import InputError
from evograsp.jsonio import dumps, read_json, write_json
from evograsp.paths import FolderLock


def read_back(settings: Mapping[str, Any]) -> dict:
    """``settings`` as a stored record reads back (tuples as lists, NaN and the infinities as None): the
    form two records are compared in, so that writing a record never makes it differ from itself."""
    return json.loads(dumps(dict(settings)))


def changed_settings(stored: Mapping[str, Any], now: Mapping[str, Any], ignore: Collection[str] = ()) -> list[str]:
    """The names, sorted, of the settings both records hold with different values (``ignore`` aside). A
    setting only one of them holds (a run older than that setting, or one that has been removed) cannot be
    compared, so it is no difference."""
    stored, now = read_back(stored), read_back(now)
    return [k for k in sorted(stored) if k not in ignore and k in now and stored[k] != now[k]]


class ResumableFolder:
    """``path`` with its settings in ``path / settings_file``.

    ``holds`` says what a refused folder holds ("a run", "a synthesis"); ``hint`` what to do then;
    ``ignore`` the settings a resumed run may change (more rounds continue the same run); ``read`` turns a
    stored record into the settings compared (a config's ``from_dict``, which checks it and fills the
    settings a record older than them lacks with their defaults); ``lock_what`` names the folder in the
    lock's refusal."""

    def __init__(
        self,
        path: str | Path,
        settings_file: str,
        *,
        holds: str = "a run",
        hint: str = "resume it with the same options or choose another --out",
        ignore: Collection[str] = (),
        read: Callable[[dict], Mapping[str, Any]] | None = None,
        lock_what: str = "run folder",
    ):
        self.path = Path(path)
        self.settings_path = self.path / settings_file
        self.holds, self.hint, self.ignore, self.read = holds, hint, tuple(ignore), read
        self._lock = FolderLock(self.path, lock_what)

    def lock(self) -> None:
        """Hold the folder's lock for this object's life (see :class:`~evograsp.paths.FolderLock`), or
        until :meth:`unlock`: two processes never work in one folder."""
        self._lock.acquire()

    def unlock(self) -> None:
        self._lock.release()

    def __enter__(self) -> ResumableFolder:
        self.lock()
        return self

    def __exit__(self, *exc) -> None:
        self.unlock()

    def stored_settings(self) -> Mapping[str, Any] | None:
        """The settings recorded here (through ``read``), or None if none are."""
        if not self.settings_path.is_file():
            return None
        stored = read_json(self.settings_path)
        if not isinstance(stored, dict):
            raise InputError(f"{self.settings_path}: not a settings record; start over with another --out")
        return self.read(stored) if self.read is not None else stored

    def check_settings(self, settings: Mapping[str, Any]) -> None:
        """Refuse ``settings`` if the folder records others; writes nothing, so a caller can check before
        it writes anything into the folder."""
        stored = self.stored_settings()
        if stored is None:
            return
        differ = changed_settings(stored, settings, self.ignore)
        if differ:
            old, now = read_back(stored), read_back(settings)
            shown = ", ".join(f"{k} {old[k]!r} → {now[k]!r}" for k in differ[:3])
            raise InputError(
                f"{self.path} holds {self.holds} with other settings ({shown}{', …' if len(differ) > 3 else ''}): "
                f"{self.hint}"
            )

    def write_settings(self, settings: Mapping[str, Any]) -> None:
        """Record ``settings`` (atomically), holding the folder's lock: only the process working here writes them."""
        self.lock()
        write_json(self.settings_path, dict(settings))
