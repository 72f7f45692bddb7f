"""The judge: a MuJoCo shake test of grasps (protocol v3 by default; v2, v1, dexgraspbench selectable) and its metrics.

``from evograsp.sim import PROTOCOL_V2, PROTOCOL_V1, Protocol, evaluate_object, evaluate_set``. The names are
imported on first use, so a simulation worker process (which needs only :mod:`evograsp.sim.worker`,
numpy and mujoco) never loads torch.
"""

from __future__ import annotations

from evograsp.lazy import lazy_exports

_EXPORTS = {
    "Protocol": "evograsp.sim.protocol",
    "PROTOCOL_V1": "evograsp.sim.protocol",
    "PROTOCOL_V1_STRICT": "evograsp.sim.protocol",
    "PROTOCOL_V2": "evograsp.sim.protocol",
    "PROTOCOL_DEXGRASPBENCH": "evograsp.sim.protocol",
    "PROTOCOL_V3": "evograsp.sim.protocol",
    "PROTOCOL_V3_TABLE": "evograsp.sim.protocol",
    "tabletop_protocol": "evograsp.sim.protocol",
    "PROTOCOLS": "evograsp.sim.protocol",
    "DEFAULT_PROTOCOL": "evograsp.sim.protocol",
    "get_protocol": "evograsp.sim.protocol",
    "ObjectResult": "evograsp.sim.evaluate",
    "SetResult": "evograsp.sim.evaluate",
    "evaluate_object": "evograsp.sim.evaluate",
    "evaluate_set": "evograsp.sim.evaluate",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
