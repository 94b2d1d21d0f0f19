"""The landing state machine: table-driven, every transition carries its reason.

Stages (thesis Fig. 3.1): RENDEZVOUS -> ACQUISITION -> TRACKING (align over
the pad) -> DESCENT (height ramp, frozen while the error is large) -> FINAL
(blind, on prediction, below the height where the pad leaves the view) ->
LANDED; a go-around climbs from FINAL back to DESCENT.  ABORT holds at a safe height and then hands back (-> IDLE).
A transition not in :data:`TRANSITIONS` raises :class:`IllegalTransition`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from estimation.measurements import Phase

P = Phase

#: Legal transitions and what each one means.  Anything else is a bug in the caller.
TRANSITIONS: dict[tuple[Phase, Phase], str] = {
    (P.IDLE, P.RENDEZVOUS): "started far from the target",
    (P.IDLE, P.ACQUISITION): "started near the target",
    (P.IDLE, P.TRACKING): "started with the pad in view",
    (P.RENDEZVOUS, P.ACQUISITION): "inside the hand-over radius or time-to-go",
    (P.RENDEZVOUS, P.TRACKING): "pad seen during the approach",
    (P.RENDEZVOUS, P.ABORT): "abort",
    (P.ACQUISITION, P.TRACKING): "pad acquired",
    (P.ACQUISITION, P.RENDEZVOUS): "target ran away",
    (P.ACQUISITION, P.ABORT): "abort",
    (P.TRACKING, P.DESCENT): "aligned over the pad",
    (P.TRACKING, P.ACQUISITION): "pad lost",
    (P.TRACKING, P.ABORT): "abort",
    (P.DESCENT, P.TRACKING): "re-align (climb back / error large)",
    (P.DESCENT, P.FINAL): "below the blind height",
    (P.DESCENT, P.ACQUISITION): "pad lost",
    (P.DESCENT, P.LANDED): "touched down",
    (P.DESCENT, P.ABORT): "abort",
    (P.FINAL, P.LANDED): "touched down",
    (P.FINAL, P.ACQUISITION): "final descent did not touch down / pad lost",
    (P.FINAL, P.DESCENT): "go-around: drifting off the deck, climb back and re-align",
    (P.FINAL, P.ABORT): "abort",
    (P.ABORT, P.IDLE): "handed back",
    (P.LANDED, P.IDLE): "handed back after landing",
}

ACTIVE = frozenset({P.RENDEZVOUS, P.ACQUISITION, P.TRACKING, P.DESCENT, P.FINAL})


class IllegalTransition(RuntimeError):
    """A transition the table does not allow (a logic error, never a flight condition)."""


@dataclass(frozen=True)
class Transition:
    t_s: float
    from_phase: Phase
    to_phase: Phase
    reason: str

    def as_tuple(self) -> tuple[float, Phase, Phase, str]:
        return (self.t_s, self.from_phase, self.to_phase, self.reason)


@dataclass
class StateMachine:
    phase: Phase = P.IDLE
    t_entered_s: float = 0.0
    reason: str = ""
    history: list[Transition] = field(default_factory=list)

    def can(self, to: Phase) -> bool:
        return (self.phase, to) in TRANSITIONS

    def go(self, t_s: float, to: Phase, reason: str) -> Transition:
        if not reason:
            raise ValueError("every transition needs a reason")
        if (self.phase, to) not in TRANSITIONS:
            raise IllegalTransition(f"{self.phase.value} -> {to.value} is not a legal transition ({reason})")
        tr = Transition(float(t_s), self.phase, to, reason)
        self.history.append(tr)
        self.phase, self.t_entered_s, self.reason = to, float(t_s), reason
        return tr

    def time_in_phase(self, t_s: float) -> float:
        return float(t_s) - self.t_entered_s

    @property
    def active(self) -> bool:
        return self.phase in ACTIVE
