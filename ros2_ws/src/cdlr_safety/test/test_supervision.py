"""The supervisor's stop rules (ROS-free): latch, reasons, hard limits, reset refusal."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from cdlr_model.config import default_config
from cdlr_safety.supervision import SafetySupervisor, SupervisorLimits

SAFE_P = np.array([0.25, 0.84, 0.45])
SAFE_T = np.array([60.0, 60.0, 60.0, 60.0])


class ScriptedEvaluator:
    """Returns the index it is told to, so the latch logic is tested on its own."""

    def __init__(self):
        self.index = 0.1

    def evaluate(self, P, T, speed):
        return SimpleNamespace(index=self.index, reason='' if self.index > 0 else 'infeasible')


@pytest.fixture
def sup():
    return SafetySupervisor(default_config(), ScriptedEvaluator(),
                            SupervisorLimits(reset_min_safe_time=0.5, tracker_timeout=0.0))


def test_safe_sample_does_not_latch(sup):
    v = sup.evaluate(0.0, SAFE_P, 0.05, SAFE_T)
    assert v.safe and not sup.latched
    assert v.index == pytest.approx(0.1)


def test_index_below_threshold_latches_with_reason(sup):
    sup.evaluator.index = 0.005
    sup.evaluate(1.25, SAFE_P, 0.0, SAFE_T)
    assert sup.latched
    assert sup.stop.condition == 'index_below_threshold'
    assert sup.stop.value == pytest.approx(0.005)
    assert sup.stop.time == pytest.approx(1.25)
    # the latch holds even when the index recovers
    sup.evaluator.index = 0.1
    sup.evaluate(1.3, SAFE_P, 0.0, SAFE_T)
    assert sup.latched and sup.stop.condition == 'index_below_threshold'


@pytest.mark.parametrize('P,speed,T,condition', [
    (SAFE_P, 0.0, [600.0, 60, 60, 60], 'over_tension'),
    (SAFE_P, 0.0, [0.2, 60, 60, 60], 'slack_cable'),
    (SAFE_P, 0.9, SAFE_T, 'over_speed'),
    ([0.25, 0.84, 0.78], 0.0, SAFE_T, 'outside_workspace'),
    ([math.nan, 0.84, 0.4], 0.0, SAFE_T, 'non_finite_input'),
    (SAFE_P, 0.0, [60, math.inf, 60, 60], 'non_finite_input'),
])
def test_hard_limits(sup, P, speed, T, condition):
    v = sup.evaluate(0.0, P, speed, T)
    assert not v.safe
    assert sup.stop.condition == condition
    assert v.index >= 0.0


def test_tracker_disagreement_and_staleness():
    sup = SafetySupervisor(default_config(), ScriptedEvaluator(),
                           SupervisorLimits(tracker_disagreement=0.01, tracker_timeout=0.2))
    assert sup.evaluate(0.0, SAFE_P, 0.0, SAFE_T, tracker_P=SAFE_P + 0.005, tracker_time=0.0).safe
    assert sup.tracker_gap == pytest.approx(0.005 * 3 ** 0.5) and sup.tracker_gap_max == sup.tracker_gap
    v = sup.evaluate(0.01, SAFE_P, 0.0, SAFE_T, tracker_P=SAFE_P + [0.0, 0.02, 0.0], tracker_time=0.0)
    assert sup.stop.condition == 'tracker_disagreement'
    assert v.violations[0][1] == pytest.approx(0.02)
    assert sup.tracker_gap == pytest.approx(0.02) and sup.tracker_gap_max == pytest.approx(0.02)
    sup2 = SafetySupervisor(default_config(), ScriptedEvaluator(), SupervisorLimits(tracker_timeout=0.2))
    sup2.evaluate(0.5, SAFE_P, 0.0, SAFE_T, tracker_time=0.0)
    assert sup2.stop.condition == 'stale_optical_position'


def test_reset_refused_while_unsafe_and_until_safe_long_enough(sup):
    sup.evaluator.index = 0.0
    sup.evaluate(0.0, SAFE_P, 0.0, SAFE_T)
    ok, msg = sup.request_reset()
    assert not ok and 'still unsafe' in msg and 'index_below_threshold' in msg
    sup.evaluator.index = 0.2
    sup.evaluate(1.0, SAFE_P, 0.0, SAFE_T)
    ok, msg = sup.request_reset()
    assert not ok and 'required' in msg          # safe for 0 s < 0.5 s
    sup.evaluate(1.6, SAFE_P, 0.0, SAFE_T)
    ok, msg = sup.request_reset()
    assert ok and not sup.latched


def test_stale_stream_latches_and_blocks_reset(sup):
    sup.evaluate(0.0, SAFE_P, 0.0, SAFE_T)
    sup.report_stale('tensions', 0.3)
    assert sup.latched and sup.stop.condition == 'stale_tensions'
    sup.evaluate(5.0, SAFE_P, 0.0, SAFE_T)
    assert not sup.request_reset()[0]
    sup.report_fresh('tensions')
    sup.evaluate(5.1, SAFE_P, 0.0, SAFE_T)
    sup.evaluate(6.0, SAFE_P, 0.0, SAFE_T)
    assert sup.request_reset()[0]


def test_invalid_limits_name_the_parameter():
    with pytest.raises(ValueError, match="'slack_threshold'"):
        SafetySupervisor(default_config(), ScriptedEvaluator(), SupervisorLimits(slack_threshold=-1.0))


def test_reset_needs_margin_above_threshold(sup):
    """Hysteresis: an index just above S* does not clear a stop."""
    sup.evaluator.index = 0.005
    sup.evaluate(0.0, SAFE_P, 0.0, SAFE_T)
    sup.evaluator.index = 0.012            # above S* = 0.01, below 1.5 x S*
    sup.evaluate(1.0, SAFE_P, 0.0, SAFE_T)
    sup.evaluate(3.0, SAFE_P, 0.0, SAFE_T)
    ok, msg = sup.request_reset()
    assert not ok and 'reset level' in msg
    sup.evaluator.index = 0.02
    sup.evaluate(3.1, SAFE_P, 0.0, SAFE_T)
    sup.evaluate(3.7, SAFE_P, 0.0, SAFE_T)
    assert sup.request_reset()[0]


# ---- a start from hanging (start_pretension): the index and slack rules arm once pretensioned

def _starting(**kw):
    return SafetySupervisor(default_config(), ScriptedEvaluator(),
                            SupervisorLimits(tracker_timeout=0.0, start_pretension=12.0, **kw))


def test_the_index_rule_waits_until_every_cable_is_pretensioned():
    sup = _starting()
    sup.evaluator.index = 0.004                      # hanging: about 5 N per cable, the index below S*
    hanging = np.array([5.0, 5.5, 0.6, 5.2])         # one cell reads below the slack level (offset, noise)
    for k in range(200):
        v = sup.evaluate(k * 1e-3, SAFE_P, 0.0, hanging)
        assert v.safe, v.violations
    assert sup.arming_state == 'pretensioning' and sup.armed_at is None
    sup.evaluator.index = 0.05
    t = 0.2
    while sup.arming_state != 'armed':               # every cable up for the dwell (0.5 s, 50 ms low-pass)
        t += 1e-3
        assert sup.evaluate(t, SAFE_P, 0.0, SAFE_T).safe
        assert t < 1.0
    assert sup.armed_at == pytest.approx(t) and 0.5 <= t - 0.2 <= 0.6
    sup.evaluator.index = 0.005                      # armed: S* applies
    sup.evaluate(t + 1e-3, SAFE_P, 0.0, SAFE_T)
    assert sup.latched and sup.stop.condition == 'index_below_threshold'


def test_the_other_rules_apply_during_the_start():
    sup = _starting()
    sup.evaluator.index = 0.0
    sup.evaluate(0.0, [0.25, 0.84, 0.78], 0.0, SAFE_T)
    assert sup.latched and sup.stop.condition == 'outside_workspace'


@pytest.mark.parametrize('series,condition', [
    ([[5.0] * 4] * 7001, 'start_timeout'),                               # never pretensioned
    ([[60.0] * 4] * 100 + [[60.0, 60.0, 0.5, 60.0]], 'start_slack'),    # up, then a cable lost its load
])
def test_a_start_that_fails_stops_naming_why(series, condition):
    sup = _starting()
    for k, T in enumerate(series):
        sup.evaluate(k * 1e-3, SAFE_P, 0.0, np.array(T))
        if sup.latched:
            break
    assert sup.latched and sup.stop.condition == condition, sup.stop
    assert 'cable' in sup.stop.detail


def test_start_limits_are_checked():
    for kw, name in [({'start_pretension': 0.5}, 'start_pretension'), ({'start_timeout': 0.2}, 'start_timeout'),
                     ({'start_pretension': -1.0}, 'start_pretension')]:
        limits = SupervisorLimits(**{'start_pretension': 12.0, **kw})
        with pytest.raises(ValueError, match=name):
            SafetySupervisor(default_config(), ScriptedEvaluator(), limits)


@pytest.mark.parametrize('stamps, missed', [
    ([], 0),
    ([5_000_000], 0),
    ([0, 1_000_000, 2_000_000, 3_000_000], 0),                       # every sample of the grid
    ([0, 1_000_000, 4_000_000, 5_000_000], 2),                       # a hole of two
    ([0, 3_000_000, 4_000_000], 2),                                  # the hole before the step is known
    ([i * 1_000_000 for i in range(4001) if not 1000 <= i < 1241], 241),   # the replay test's loss
    ([0, 2_000_000, 4_000_000], 0),                                  # a coarser grid (500 Hz)
])
def test_missed_samples_counts_the_holes_of_the_stamp_grid(stamps, missed):
    from cdlr_safety.supervision import MissedSamples
    counter = MissedSamples()
    for t in stamps:
        counter.add(t)
    assert counter.missed == missed
    assert counter.evaluated == len(stamps)
