"""Table-driven landing state machine: every legal transition, illegal ones raise."""

import itertools

import pytest

from estimation.measurements import Phase
from guidance.state_machine import TRANSITIONS, IllegalTransition, StateMachine


@pytest.mark.parametrize("edge", sorted(TRANSITIONS, key=lambda e: (e[0].value, e[1].value)), ids=lambda e: f"{e[0].value}->{e[1].value}")
def test_every_legal_transition_records_its_reason(edge):
    src, dst = edge
    sm = StateMachine(phase=src)
    tr = sm.go(12.5, dst, "because")
    assert sm.phase == dst and sm.reason == "because"
    assert sm.history[-1] == tr and tr.as_tuple() == (12.5, src, dst, "because")
    assert sm.time_in_phase(13.0) == pytest.approx(0.5)


ILLEGAL = [(a, b) for a, b in itertools.product(Phase, Phase) if (a, b) not in TRANSITIONS]


@pytest.mark.parametrize("edge", ILLEGAL, ids=lambda e: f"{e[0].value}->{e[1].value}")
def test_illegal_transitions_raise_and_change_nothing(edge):
    src, dst = edge
    sm = StateMachine(phase=src)
    with pytest.raises(IllegalTransition):
        sm.go(1.0, dst, "nope")
    assert sm.phase == src and sm.history == []


def test_a_transition_needs_a_reason():
    sm = StateMachine()
    with pytest.raises(ValueError):
        sm.go(0.0, Phase.RENDEZVOUS, "")


def test_every_active_phase_can_abort_and_abort_hands_back():
    for ph in (Phase.RENDEZVOUS, Phase.ACQUISITION, Phase.TRACKING, Phase.DESCENT, Phase.FINAL):
        assert (ph, Phase.ABORT) in TRANSITIONS
    assert (Phase.ABORT, Phase.IDLE) in TRANSITIONS
    assert not any(src == Phase.LANDED and dst != Phase.IDLE for src, dst in TRANSITIONS)
