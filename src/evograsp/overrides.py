"""``key=value,...`` overrides of a frozen dataclass's fields, each value read as the type of the field's
default: the one parser of the spelling that scripts use to vary a configuration on the command line
(``bench/bench_evolution_tuning.py --config NAME=key=value,...``).

``sim.protocol.protocol_variant`` (``NAME:field=value,...``) reads its assignments itself: it also takes
``None`` for any field and tuples of floats, and its spelling is recorded as a protocol's version.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from evograsp.errors import InputError

#: the spellings of true (any other value of a boolean field is false)
TRUE = ("1", "true", "yes")


def split_assignments(text: str) -> list[tuple[str, str]]:
    """``"a=1,b=x"`` → ``[("a", "1"), ("b", "x")]``; empty items are skipped, an item without ``=`` is an
    :class:`InputError`."""
    out = []
    for item in filter(None, text.split(",")):
        key, eq, value = item.partition("=")
        if not eq:
            raise InputError(f"'{item}' in '{text}': expected key=value")
        out.append((key, value))
    return out


def parse_value(text: str, default: Any) -> Any:
    """``text`` as a value of the type of ``default``: a bool from :data:`TRUE`, an int, a float (or
    ``none``: None, where the default is a float or None), else the text itself. A ``ValueError`` if it is
    not one."""
    if isinstance(default, bool):
        return text.lower() in TRUE
    if isinstance(default, int):
        return int(text)
    if isinstance(default, float) or default is None:
        return None if text.lower() == "none" else float(text)
    return text


def parse_overrides(text: str, defaults: Any) -> dict[str, Any]:
    """The fields of the dataclass instance ``defaults`` that ``text`` (``key=value,...``) overrides, each
    parsed as its default's type (:func:`parse_value`). An unknown field or a value of the wrong type is
    an :class:`InputError` naming it."""
    what = type(defaults).__name__
    fields = {f.name for f in dataclasses.fields(defaults)}
    out = {}
    for key, value in split_assignments(text):
        if key not in fields:
            raise InputError(f"unknown {what} field {key!r}")
        try:
            out[key] = parse_value(value, getattr(defaults, key))
        except ValueError:
            raise InputError(f"{what} field {key}: {value!r} is not a value of it") from None
    return out
