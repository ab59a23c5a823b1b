"""The limb's start procedure (cdlr_control.pretension_start): hanging -> pretensioned, its checks."""
import math

import numpy as np
import pytest

from cdlr_control.pretension_start import PretensionStart, PretensionStartParams, TensionRamp

DT = 1e-3


def _params(**kw) -> PretensionStartParams:
    """The check's parameters at a 15 N floor (the cases below are written for it; the default is 25 N)."""
    return PretensionStartParams(**{'floor': 15.0, **kw})


def _run(start, tension_of_t, duration):
    d = None
    for k in range(int(round(duration / DT)) + 1):
        d = start.update(k * DT, tension_of_t(k * DT))
        if not d.hold or d.failed:
            return k * DT, d
    return duration, d


def test_ready_after_the_dwell_above_floor_minus_margin():
    start = PretensionStart(_params(floor=15.0, margin=3.0, dwell=0.5, timeout=5.0, filter_time=0.0))
    ramp = lambda t: np.full(4, 5.3 + 10.0 * min(t, 1.0))      # 5.3 N hanging -> 15.3 N over 1 s
    t, d = _run(start, ramp, 5.0)
    # 12 N (floor - margin) is reached at t = 0.67 s, ready 0.5 s later
    assert d.state == 'ready' and not d.hold
    assert t == pytest.approx(0.67 + 0.5, abs=2 * DT)
    assert start.update(t + DT, np.zeros(4)).state == 'ready'    # latched: the supervisor judges from here


def test_a_dip_restarts_the_dwell():
    start = PretensionStart(_params(dwell=0.5, filter_time=0.0))
    dip = lambda t: np.array([16.0, 16.0, 16.0, 11.0 if 0.3 <= t < 0.31 else 16.0])
    t, d = _run(start, dip, 5.0)
    assert d.state == 'ready' and t == pytest.approx(0.31 + 0.5, abs=2 * DT)


def test_timeout_brakes_and_names_the_lowest_cable():
    start = PretensionStart(_params(timeout=2.0))
    t, d = _run(start, lambda t: np.array([14.0, 13.0, 9.5, 14.0]), 3.0)
    assert d.failed and d.reason == 'timeout' and t == pytest.approx(2.0)
    assert 'cable 3 at 9.5 N (filtered)' in d.detail


def test_noise_around_the_margin_does_not_restart_the_dwell():
    # 13 N measured (a cell reading 2 N low) with 1 N RMS noise: raw samples cross 12 N every few ms
    rng = np.random.default_rng(0)
    noisy = lambda t: 13.0 + rng.normal(0.0, 1.0, 4)
    t, d = _run(PretensionStart(_params(dwell=0.5)), noisy, 5.0)
    assert d.state == 'ready' and t < 1.0
    t, d = _run(PretensionStart(_params(dwell=0.5, filter_time=0.0)), noisy, 5.0)
    assert d.failed and d.reason == 'timeout'


def test_over_tension_brakes_at_once():
    start = PretensionStart(_params(t_max=100.0))
    t, d = _run(start, lambda t: np.array([10.0, 10.0, 150.0 if t > 0.1 else 10.0, 10.0]), 1.0)
    assert d.failed and d.reason == 'over_tension' and 'cable 3' in d.detail and t == pytest.approx(0.101)


def test_a_cable_that_slackens_after_it_was_up_brakes():
    start = PretensionStart(_params(dwell=1.0))
    t, d = _run(start, lambda t: np.array([16.0, 0.2 if t > 0.4 else 16.0, 16.0, 16.0]), 2.0)
    assert d.failed and d.reason == 'slack' and 'cable 2' in d.detail


def test_slack_while_hanging_is_not_a_fault_until_the_timeout():
    # a cable below the slack level that has never been up: still pretensioning (the timeout judges)
    start = PretensionStart(_params(timeout=1.0))
    d = start.update(0.0, [0.5, 5.0, 5.0, 5.0])
    assert d.state == 'pretensioning' and d.hold and d.lowest == 0.5


def test_non_finite_tension_brakes():
    start = PretensionStart(_params())
    d = start.update(0.0, [5.0, math.nan, 5.0, 5.0])
    assert d.failed and d.reason == 'sensor'


@pytest.mark.parametrize('kw', [{'margin': 15.0}, {'t_max': 10.0}, {'timeout': 0.1, 'dwell': 0.5},
                                {'floor': math.inf}, {'dwell': -1.0}])
def test_refused_parameters(kw):
    with pytest.raises(ValueError):
        _params(**kw)


def test_tension_ramp_from_the_first_tensions_to_the_plan():
    ramp = TensionRamp([15.0, 16.0, 17.0, 18.0], 0.04, ramp=1.0, gain=0.0)
    assert ramp.torque(2.0, [5.0] * 4) == pytest.approx(0.04 * np.full(4, 5.0))   # starts where it hangs
    assert ramp.torque(2.5, [5.0] * 4) == pytest.approx(0.04 * np.array([10.0, 10.5, 11.0, 11.5]))
    assert ramp.torque(3.5, [5.0] * 4) == pytest.approx(0.04 * np.array([15.0, 16.0, 17.0, 18.0]))


def test_tension_ramp_integral_closes_on_the_measured_tensions_and_is_clamped():
    # a drum whose friction holds back 4 N: the integral adds it; a stuck cable: clamped at max_correction
    ramp = TensionRamp([15.0] * 4, 0.04, ramp=0.0, gain=20.0, max_correction=10.0)
    T = np.full(4, 15.0)
    for k in range(2000):
        tau = ramp.torque(k * 1e-3, T)
        T = tau / 0.04 - np.array([4.0, 0.0, 0.0, 0.0])
        T[3] = 0.0                                   # never follows
    assert T[0] == pytest.approx(15.0, abs=0.05) and T[1] == pytest.approx(15.0)
    assert ramp.integral[3] == pytest.approx(10.0)


def test_tension_ramp_refuses_a_bad_plan():
    with pytest.raises(ValueError):
        TensionRamp([15.0, math.nan, 15.0, 15.0], 0.04)
    with pytest.raises(ValueError):
        TensionRamp([15.0] * 4, 0.0)
