"""The data engine's settings (torch-free: ``evograsp data synth``'s option defaults are read from here)."""

from __future__ import annotations

from dataclasses import dataclass, fields
from types import SimpleNamespace

from evograsp.bounds import MAX_DRAWS, check_number
from evograsp.errors import InputError
from evograsp.jsonio import JsonConfig
from evograsp.sampling.defaults import DEFAULT_PROJECT_STEPS

PROPOSERS = ("model", "optimizer")


@dataclass(frozen=True)
class SynthConfig(JsonConfig):
    #: grasps proposed per object and proposer
    num: int = 32
    proposers: tuple[str, ...] = ("model",)
    #: model folder of the ``model`` proposer ("" = the hand's shipped consistency model); a model of ``hand``
    model: str = ""
    steps: int = 4
    project_steps: int = DEFAULT_PROJECT_STEPS
    optimizer_steps: int = 200
    #: protocol version of the judge ("" = the default)
    protocol: str = ""
    seed: int = 0
    #: the hand whose grasps are made (a registry name); the model proposer's model must be this hand's
    hand: str = "shadow"

    def __post_init__(self):
        object.__setattr__(self, "proposers", tuple(self.proposers))
        if self.num < 1:
            raise InputError(f"--num must be at least 1, got {self.num}")
        check_number(self.num, "--num", low=1, high=MAX_DRAWS, integer=True, why=" (grasps that fit in memory)")
        bad = [p for p in self.proposers if p not in PROPOSERS]
        if bad or not self.proposers:
            raise InputError(f"--proposer must be one of {', '.join(PROPOSERS)}, got {', '.join(bad) or 'none'}")
        if len(set(self.proposers)) != len(self.proposers):
            raise InputError("each --proposer once")
        if self.steps < 1 or self.project_steps < 0 or self.optimizer_steps < 1:
            raise InputError("--steps and --optimizer-steps must be positive, --project ≥ 0")
        from evograsp.hand.registry import get_hand

        get_hand(self.hand)  # an unknown hand is one line here, before anything is written


#: the defaults of :class:`SynthConfig`, read without building one (its check loads the hand registry)
SYNTH_DEFAULTS = SimpleNamespace(**{f.name: f.default for f in fields(SynthConfig)})
