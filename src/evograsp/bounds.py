"""One check for the numbers a user gives: finite, of the right type, within documented bounds.

Every option and config field that is a size, a rate or a scale goes through :func:`check_number`, so
``nan``, ``inf``, a string where a number belongs and a size that cannot fit in memory are refused at
the boundary in one line (an :class:`~evograsp.errors.InputError` naming the value and its bounds)
instead of surfacing as garbage output or an allocation failure minutes later.
"""

from __future__ import annotations

import math
import numbers

from evograsp.errors import InputError

#: The most grasps one sampling call draws (``num × oversample``): each carries the hand's surface
#: points through every step, so this is what fits in a few GB of memory.
MAX_DRAWS = 65_536


def check_number(
    value,
    name: str,
    *,
    low: float | None = None,
    high: float | None = None,
    integer: bool = False,
    low_open: bool = False,
    why: str = "",
) -> float | int:
    """``value`` if it is a finite number (an integer if ``integer``) within ``[low, high]``
    (``(low, high]`` if ``low_open``); otherwise an :class:`InputError` naming ``name`` and the bounds."""
    kind = "an integer" if integer else "a number"
    ok_type = isinstance(value, numbers.Integral if integer else numbers.Real) and not isinstance(value, bool)
    if not ok_type or not math.isfinite(value):
        raise InputError(f"{name} must be {kind}{_range(low, high, low_open)}, got {value!r}{why}")
    if (low is not None and (value <= low if low_open else value < low)) or (high is not None and value > high):
        raise InputError(f"{name} must be {_range(low, high, low_open).strip() or kind}, got {value!r}{why}")
    return value


def _range(low, high, low_open) -> str:
    if low is not None and high is not None:
        return f" in ({low:g}, {high:g}]" if low_open else f" between {low:g} and {high:g}"
    if low is not None:
        return f" {'above' if low_open else 'at least'} {low:g}"
    if high is not None:
        return f" at most {high:g}"
    return ""


def check_draws(num: int, oversample: int = 1) -> None:
    """``num × oversample`` grasps drawn at once must fit in memory (:data:`MAX_DRAWS`)."""
    if num * oversample > MAX_DRAWS:
        raise InputError(
            f"--num × --oversample is {num * oversample:g} grasps drawn at once, more than the {MAX_DRAWS} that fit "
            "in memory: ask for fewer (or run several --seed values)"
        )


def check_scale(scale, name: str = "scale") -> float:
    """A mesh scale: a finite, positive number (the factor from the mesh's units to metres)."""
    return check_number(scale, name, low=0, low_open=True, why=" (the factor from the mesh's units to metres)")
