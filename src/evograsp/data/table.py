"""A table under the object: a plane of normal +z in the object frame, at a height (m) in that frame.

A grasp file records its table in ``info["table"]`` (``{"height": z, "normal": [0, 0, 1]}``) so that
``eval``, ``export`` and ``view`` find it without the flag repeating it (``--table`` / ``--table-height`` on
a command override it). Without a height the table lies at each object's lowest vertex (the scaled mesh in
its own frame): the object stands on it as it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from evograsp.errors import InputError

NORMAL = (0.0, 0.0, 1.0)
#: m: a table this little above an object's lowest vertex still counts as under it (float32 meshes)
TOLERANCE = 1e-6


@dataclass(frozen=True)
class Table:
    """``height``: m in the object frame; None: each object's lowest vertex."""

    height: float | None = None

    def __post_init__(self):
        if self.height is not None and not (isinstance(self.height, (int, float)) and math.isfinite(self.height)):
            raise InputError(f"a table height must be a finite number of metres, got {self.height!r}")

    def height_for(self, obj) -> float:
        """m: this table's height under ``obj`` (a :class:`~evograsp.objects.GraspObject`); an
        :class:`InputError` if the object would stand inside it."""
        low = lowest_point(obj)
        if self.height is None:
            return low
        if self.height > low + TOLERANCE:
            raise InputError(
                f"table height {self.height:g} m is above {obj.name}'s lowest point ({low:.4f} m in its frame): "
                "the object would be inside the table"
            )
        return float(self.height)

    def to_info(self, height: float | None = None) -> dict:
        """The grasp file's ``info["table"]`` (``height``: the resolved one to record, else this table's)."""
        h = self.height if height is None else height
        return {"height": None if h is None else float(h), "normal": list(NORMAL)}

    @staticmethod
    def from_info(info: dict) -> Table | None:
        """The table a grasp file's info records (None: none)."""
        rec = info.get("table")
        if rec is None:
            return None
        if not isinstance(rec, dict) or "height" not in rec:
            raise InputError(f"the grasp file's table is {rec!r}, not {{'height': z, 'normal': [0, 0, 1]}}")
        normal = rec.get("normal", list(NORMAL))
        if [float(v) for v in normal] != list(NORMAL):
            raise InputError(f"the grasp file's table has normal {normal}: only a table of normal +z is supported")
        return Table(rec["height"])


def check_table_flags(table: bool | None, height: float | None) -> None:
    """A command's ``--table`` / ``--table-height`` make sense together (checked before any file is read)."""
    if height is not None and not table:
        raise InputError("--table-height needs --table")


def resolve_table(info: dict, table: bool | None, height: float | None) -> Table | None:
    """The table a command uses: its flags over the grasp file's own. ``table``: True (``--table``, at
    ``height`` or each object's lowest vertex), False (``--no-table``: none), None (the file's, if any)."""
    check_table_flags(table, height)
    if table is None:
        return Table.from_info(info)
    return Table(height) if table else None


def lowest_point(obj) -> float:
    """m: the lowest vertex of the object's (scaled) mesh in its own frame."""
    return float(obj.mesh.vertices[:, 2].min())


def table_depth(hand, poses: torch.Tensor, height: torch.Tensor | float) -> torch.Tensor:
    """(B,) m: how far the hand's lowest surface point lies under the table at ``height`` ((B,) or one
    number) for poses (B, 9 + J); 0 when the whole hand is above it. No gradient."""
    with torch.no_grad():
        z = hand.surface_points(poses.to(hand.dtype))[..., 2]
        h = torch.as_tensor(height, dtype=z.dtype).reshape(-1, 1)
        return torch.relu(h - z).amax(-1)
