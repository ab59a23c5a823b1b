"""ControlGate: the fsmva node's start, freeze and lockstep pairing policy, without DDS."""
import math

import pytest

from cdlr_control.gate import FREEZE, RESUME, ControlGate


class Controller:
    """Stands in for FsmvaController's frozen flag, applying the gate's transitions as the node does."""

    def __init__(self):
        self.frozen = False
        self.resumed_at = []

    def apply(self, change, gate):
        if change is None:
            return None
        if change.action == FREEZE:
            self.frozen = True
        else:
            self.frozen = False
            self.resumed_at.append(gate.last_t)
        return change.action


def test_wall_clock_starts_frozen_and_starts_the_reference_on_the_first_heartbeat():
    gate, ctrl = ControlGate(lockstep=False), Controller()
    first = gate.transition(ctrl.frozen)
    assert first.action == FREEZE and not first.warning and 'waiting' in first.message
    ctrl.apply(first, gate)
    assert gate.transition(ctrl.frozen) is None          # already frozen: nothing to do
    assert gate.index_arrived(0.5)
    start = gate.transition(ctrl.frozen)
    assert start.action == RESUME and not start.warning and 'started' in start.message
    ctrl.apply(start, gate)
    assert not gate.awaiting_start and not ctrl.frozen
    assert gate.transition(ctrl.frozen) is None


@pytest.mark.parametrize('hold', ['estop', 'brake'])
def test_the_start_waits_while_the_estop_or_the_brake_is_on(hold):
    gate, ctrl = ControlGate(), Controller()
    ctrl.apply(gate.transition(ctrl.frozen), gate)
    getattr(gate, f'set_{hold}')(True)
    gate.index_arrived(0.5)
    assert gate.transition(ctrl.frozen) is None and gate.awaiting_start
    getattr(gate, f'set_{hold}')(False)
    assert ctrl.apply(gate.transition(ctrl.frozen), gate) == RESUME
    assert not gate.awaiting_start


def test_lockstep_does_not_wait_for_a_start():
    gate, ctrl = ControlGate(lockstep=True), Controller()
    assert not gate.awaiting_start
    assert gate.transition(ctrl.frozen) is None


def test_estop_freezes_and_reset_resumes_at_the_last_sample_time():
    gate, ctrl = ControlGate(lockstep=True), Controller()
    gate.index_for_step(3.25)
    gate.step_done()
    gate.set_estop(True)
    freeze = gate.transition(ctrl.frozen)
    assert freeze.action == FREEZE and freeze.warning and freeze.message == 'frozen: e-stop'
    ctrl.apply(freeze, gate)
    gate.set_brake(True)
    assert gate.transition(ctrl.frozen) is None           # still held
    gate.set_estop(False)
    assert gate.transition(ctrl.frozen) is None           # the brake still holds
    gate.set_brake(False)
    resume = gate.transition(ctrl.frozen)
    assert resume.action == RESUME and resume.warning and resume.message == 'resumed after reset'
    ctrl.apply(resume, gate)
    assert ctrl.resumed_at == [3.25]


def test_the_brake_alone_names_the_driver_brake():
    gate = ControlGate(lockstep=True)
    gate.set_brake(True)
    assert gate.transition(False).message == 'frozen: driver brake'


@pytest.mark.parametrize('value', [math.nan, math.inf, -0.1, 1.5])
def test_an_unreadable_index_counts_as_zero(value):
    gate = ControlGate()
    assert not gate.index_arrived(value)
    assert gate.index == 0.0 and gate.index_count == 1


def test_wall_clock_uses_the_newest_index_and_its_age():
    gate = ControlGate(lockstep=False)
    assert gate.index_for_step(1.0) == (None, None)
    gate.step_done()
    gate.index_arrived(0.4)                               # arrived after the sample at t = 1.0
    gate.index_arrived(0.3)
    index, age = gate.index_for_step(1.004)
    assert index == 0.3 and age == pytest.approx(0.004)
    assert gate.index_for_step(0.9) == (0.3, 0.0)        # never a negative age


def test_wall_clock_computes_every_sample_at_once():
    gate = ControlGate(lockstep=False)
    for k in range(3):
        gate.push(k)
    assert [gate.next_sample() for _ in range(4)] == [0, 1, 2, None]


def _run_lockstep(gate, events):
    """Feed ('sample', k) / ('index', value) events; return [(sample, index, age)] as computed."""
    out = []
    for kind, value in events:
        if kind == 'sample':
            gate.push(value)
        else:
            gate.index_arrived(value)
        while (k := gate.next_sample()) is not None:
            index, age = gate.index_for_step(float(k))
            out.append((k, index, age))
            gate.step_done()
    return out


def test_lockstep_waits_for_the_index_of_the_previous_sample_and_uses_exactly_it():
    gate = ControlGate(lockstep=True, wait_for_index=True, dt=0.001)
    out = _run_lockstep(gate, [('sample', 0), ('index', 0.5), ('index', 0.6), ('sample', 1), ('sample', 2),
                               ('sample', 3), ('index', 0.7), ('sample', 4)])
    # sample 0 has no predecessor; 1 uses index 0 (0.5), not the newest (0.6); 3 waits for index 2 (0.7)
    assert out == [(0, None, None), (1, 0.5, 0.001), (2, 0.6, 0.001), (3, 0.7, 0.001)]
    assert list(gate.pending) == [4]
    assert set(gate.index_history) == set()               # used and older indices are dropped


def test_lockstep_without_the_supervisor_does_not_wait():
    gate = ControlGate(lockstep=True, wait_for_index=False)
    out = _run_lockstep(gate, [('sample', 0), ('sample', 1), ('index', 0.5), ('sample', 2)])
    assert [k for k, _, _ in out] == [0, 1, 2]
    assert out[2][1] == 0.5


def _lockstep_with_stops(events):
    """Feed a paired lockstep gate ('enc', k) encoder samples (pushed as sample k), ('index', k), ('estop',
    path), ('brake', path) in the order served; return the samples computed frozen."""
    gate, ctrl = ControlGate(lockstep=True, wait_for_index=True), Controller()
    frozen = []
    for kind, value in events:
        if kind == 'enc':
            gate.encoder_arrived()
            gate.push(value)
        elif kind == 'index':
            gate.index_arrived(0.5)
        elif kind == 'estop':
            gate.set_estop(True, value)
        else:
            gate.set_brake(True, value)
        ctrl.apply(gate.transition(ctrl.frozen), gate)
        while (k := gate.next_sample()) is not None:
            gate.index_for_step(k * 1e-3)
            ctrl.apply(gate.transition(ctrl.frozen), gate)      # as the node does before each step
            if ctrl.frozen:
                frozen.append(k)
            gate.step_done()
    return frozen


START = [('enc', 0), ('index', 0), ('enc', 1), ('index', 1), ('enc', 2)]


@pytest.mark.parametrize('path', ['dds', 'bus'])
@pytest.mark.parametrize('sample_3_in_first', [True, False])
def test_lockstep_estop_applies_from_the_sample_after_the_latching_one(path, sample_3_in_first):
    # the supervisor latched at sample 3 and published the e-stop between index 2 and index 3; the driver's
    # copy of sample 3 may reach the controller before or after it (a publisher preempted between readers)
    sample_3 = [('enc', 3)]
    middle = sample_3 + [('index', 2), ('estop', path)] if sample_3_in_first else \
        [('index', 2), ('estop', path)] + sample_3
    events = START + middle + [('index', 3), ('enc', 4), ('index', 4), ('enc', 5)]
    assert _lockstep_with_stops(events) == [4, 5]


@pytest.mark.parametrize('path', ['dds', 'bus'])
def test_lockstep_brake_applies_from_the_first_sample_published_after_it(path):
    # the driver braked on heartbeat 2, after publishing sample 2 and before sample 3; sample 2 is computed
    # only when index 1 is in, after the brake was served
    events = [('enc', 0), ('index', 0), ('enc', 1), ('enc', 2), ('brake', path), ('index', 1), ('index', 2),
              ('enc', 3), ('index', 3), ('enc', 4)]
    assert _lockstep_with_stops(events) == [3, 4]


def test_a_repeated_estop_keeps_its_sample_and_both_paths_must_clear():
    gate = ControlGate(lockstep=True)
    gate.set_estop(True, 'bus')                      # from sample 1
    for _ in range(3):
        gate.index_arrived(0.5)
        gate.index_for_step(0.0)
        gate.step_done()
    gate.set_estop(True, 'bus')                      # the periodic republish
    gate.set_estop(True, 'dds')                      # and the DDS copy, served later
    assert gate._estop_paths == {'bus': 1, 'dds': 1}        # the same stop: the earliest sample
    gate.set_estop(False, 'bus')
    assert gate.estop and gate.transition(True) is None      # the DDS copy still holds
    gate.set_estop(False, 'dds')
    assert not gate.estop and gate.transition(True).action == RESUME


def test_wall_clock_flags_apply_when_they_arrive():
    gate = ControlGate(lockstep=False)
    gate.set_estop(True, 'dds')
    assert gate.awaiting_start and gate.estop
    gate.awaiting_start = False
    assert gate.transition(False).message == 'frozen: e-stop'
    gate.set_estop(False, 'dds')
    gate.set_brake(True, 'bus')
    assert gate.transition(False).message == 'frozen: driver brake'
