"""The supervisor's limb rule (ROS-free): the load on a limb hinged at a hip and the cuff's distance from it."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

import cdlr_common as rc
from cdlr_model.config import default_config
from cdlr_model.limb_statics import along_limb_resultant, limb_direction
from cdlr_model.statics import cable_geometry
from cdlr_safety.supervision import LimbRule, SafetySupervisor, SupervisorLimits
from cdlr_safety.supervisor_node import PARAMS, supervisor_limits

HIP = (0.25, 0.84, 1.2)
P0 = np.array([0.25, 0.84, 0.4])          # straight below the hip: e = (0, 0, 1), |P - hip| = 0.8 m
LIMB = 0.8
T20 = np.full(4, 20.0)
# every pulley is at (0.25 +- 0.25, 0.84 +- 0.84, 0.8): u_z = 0.4 / sqrt(0.25^2 + 0.84^2 + 0.4^2) for each,
# so the resultant along the limb is 4 x 20 x 0.4 / sqrt(0.9281) and the cuff's 1 kg takes 9.81 N of it
EXPECTED_20 = 4 * 20.0 * 0.4 / math.sqrt(0.9281) - 1.0 * 9.81


class ScriptedEvaluator:
    def __init__(self):
        self.index = 0.1

    def evaluate(self, P, T, speed):
        return SimpleNamespace(index=self.index, reason='')


def _limits(**kw):
    base = dict(tracker_timeout=0.0, limb_length=LIMB, limb_hip=HIP, limb_max_compression=50.0,
                limb_length_tolerance=0.02)
    return SupervisorLimits(**{**base, **kw})


def _sup(**kw):
    return SafetySupervisor(default_config(), ScriptedEvaluator(), _limits(**kw))


def test_the_compression_of_a_known_pose_and_tensions():
    rule = LimbRule(default_config(), _limits())
    comp, dist = rule.measure(P0.tolist(), T20.tolist())
    assert comp == pytest.approx(EXPECTED_20, abs=1e-9) and comp == pytest.approx(23.4064, abs=1e-4)
    assert dist == pytest.approx(LIMB, abs=1e-12)
    sup = _sup()
    v = sup.evaluate(0.0, P0, 0.0, T20)
    assert v.safe, v.violations
    assert sup.limb_compression == pytest.approx(EXPECTED_20) and sup.limb_length_error == pytest.approx(0.0)
    assert sup.limb_compression_max == pytest.approx(EXPECTED_20)
    assert sup.limb_counts == {'limb_overload': 0, 'limb_length_mismatch': 0}


def test_the_compression_agrees_with_limb_statics_on_random_poses():
    """The scalar rule against cdlr_model.limb_statics' vectorised resultant (c - w . e, w = m g up)."""
    cfg = default_config()
    rule = LimbRule(cfg, _limits(limb_cuff_mass=1.5))
    rng = np.random.default_rng(18)
    P = rng.uniform([0.05, 0.2, 0.3], [0.45, 1.5, 0.7], (50, 3))
    T = rng.uniform(5.0, 120.0, (50, 4))
    u, _, _ = cable_geometry(cfg.pulleys, P)
    e, d = limb_direction(P, np.asarray(HIP))
    want = along_limb_resultant(u, e, T) - 1.5 * cfg.gravity * e[:, 2]
    for k in range(50):
        comp, dist = rule.measure(P[k].tolist(), T[k].tolist())
        assert comp == pytest.approx(want[k], abs=1e-9) and dist == pytest.approx(d[k], abs=1e-12)


def test_overload_stops_naming_the_compression():
    sup = _sup()
    assert sup.evaluate(0.0, P0, 0.0, T20).safe
    v = sup.evaluate(0.001, P0, 0.0, np.full(4, 45.0))         # 4 x 45 x 0.415 - 9.81 = 64.9 N > 50 N
    expected = 4 * 45.0 * 0.4 / math.sqrt(0.9281) - 9.81
    assert not v.safe and sup.latched
    assert sup.stop.condition == 'limb_overload' and sup.stop.value == pytest.approx(expected)
    assert sup.stop.time == pytest.approx(0.001) and '50 N' in sup.stop.detail
    assert sup.limb_counts['limb_overload'] == 1 and sup.limb_compression_max == pytest.approx(expected)
    sup.evaluate(0.002, P0, 0.0, np.full(4, 45.0))
    sup.evaluate(0.003, P0, 0.0, T20)                          # latched: the stop stays, counted per sample
    assert sup.latched and sup.stop.condition == 'limb_overload' and sup.limb_counts['limb_overload'] == 2
    assert 'limb_overload' in sup.status(v)


def test_length_mismatch_stops_naming_the_distance():
    sup = _sup()
    assert sup.evaluate(0.0, P0 - [0.0, 0.0, 0.019], 0.0, T20).safe       # 19 mm off: within 20 mm
    assert sup.limb_length_error == pytest.approx(0.019)
    v = sup.evaluate(0.001, P0 - [0.0, 0.0, 0.03], 0.0, T20)             # the cuff slipped 30 mm down
    assert not v.safe and sup.stop.condition == 'limb_length_mismatch'
    assert sup.stop.value == pytest.approx(0.83) and 'limb_length 0.8' in sup.stop.detail
    assert sup.limb_counts == {'limb_overload': 0, 'limb_length_mismatch': 1}
    assert sup.limb_length_error_max == pytest.approx(0.03)
    sup2 = _sup()                                             # toward the hip too (the limb out of its hip)
    sup2.evaluate(0.0, P0 + [0.0, 0.0, 0.025], 0.0, T20)
    assert sup2.stop.condition == 'limb_length_mismatch' and sup2.stop.value == pytest.approx(0.775)


def test_the_rule_is_off_without_a_limb():
    sup = SafetySupervisor(default_config(), ScriptedEvaluator(), SupervisorLimits(tracker_timeout=0.0))
    assert sup.limb is None
    v = sup.evaluate(0.0, P0 - [0.0, 0.0, 0.1], 0.0, np.full(4, 400.0))  # far off any limb, 650 N along it
    assert v.safe and not sup.latched and math.isnan(sup.limb_compression)


def test_the_rule_waits_until_the_start_is_armed():
    sup = _sup(start_pretension=12.0)
    off_sphere = P0 - [0.0, 0.0, 0.03]
    for k in range(300):                   # hanging, the cuff off the sphere and a load over the limit
        v = sup.evaluate(k * 1e-3, off_sphere, 0.0, np.array([5.0, 5.0, 150.0, 5.0]))
        assert v.safe, v.violations
    assert sup.arming_state == 'pretensioning' and sup.limb_counts == {'limb_overload': 0, 'limb_length_mismatch': 0}
    assert sup.limb_compression > 50.0 and sup.limb_compression_max == -math.inf    # measured, not judged
    t = 0.3
    while sup.arming_state != 'armed':
        t += 1e-3
        assert sup.evaluate(t, P0, 0.0, T20).safe
        assert t < 1.0
    sup.evaluate(t + 1e-3, off_sphere, 0.0, T20)                          # armed: the rule applies
    assert sup.latched and sup.stop.condition == 'limb_length_mismatch'


def test_non_finite_values_count_as_unsafe():
    sup = _sup()
    sup.evaluate(0.0, P0, 0.0, [20.0, math.nan, 20.0, 20.0])
    assert sup.latched and sup.stop.condition == 'non_finite_input'
    assert math.isnan(sup.limb_compression) and math.isnan(sup.limb_length_error)
    sup2 = _sup()
    sup2.evaluate(0.0, [math.nan, 0.84, 0.4], 0.0, T20)
    assert sup2.stop.condition == 'non_finite_input'
    rule = LimbRule(default_config(), _limits())
    comp, dist = rule.measure(list(HIP), T20.tolist())       # the cuff on the hip: no limb direction
    assert math.isnan(comp) and dist == 0.0
    assert [c for c, _, _ in rule.violations(comp, dist)] == ['limb_overload', 'limb_length_mismatch']
    assert [c for c, _, _ in rule.violations(math.inf, LIMB)] == ['limb_overload']


@pytest.mark.parametrize('kw,name', [
    ({'limb_length': -0.1}, 'limb_length'),
    ({'limb_length': math.nan}, 'limb_length'),
    ({'limb_hip': (0.25, 0.84)}, 'limb_hip'),
    ({'limb_hip': (0.25, math.inf, 1.2)}, 'limb_hip'),
    ({'limb_max_compression': 0.0}, 'limb_max_compression'),
    ({'limb_max_compression': -5.0}, 'limb_max_compression'),
    ({'limb_length_tolerance': 0.0}, 'limb_length_tolerance'),
    ({'limb_length_tolerance': 0.9}, 'limb_length_tolerance'),     # not below limb_length
    ({'limb_cuff_mass': -1.0}, 'limb_cuff_mass'),
])
def test_limb_limits_are_checked(kw, name):
    with pytest.raises(ValueError, match=f"'{name}'"):
        SafetySupervisor(default_config(), ScriptedEvaluator(), _limits(**kw))


SPECS = {p.name: p for p in PARAMS}


@pytest.mark.parametrize('name,value', [
    ('limb_length', -0.5), ('limb_length', 5.0), ('limb_hip', [0.25, 0.84]), ('limb_hip', [0.25, 0.84, 50.0]),
    ('limb_max_compression', -1.0), ('limb_max_compression', math.nan), ('limb_length_tolerance', 2.0),
    ('limb_cuff_mass', 'heavy'),
])
def test_the_node_refuses_a_bad_limb_parameter_naming_it(name, value):
    """What the node's declaration checks (rc.declare_parameters: each Param's check), ROS-free."""
    with pytest.raises(rc.ParameterError, match=f"parameter '{name}(\\[2\\])?' = "):     # limb_hip[2]: the element
        SPECS[name].check(value)


def test_the_node_refuses_a_bad_limb_combination_naming_it():
    p = {name: spec.default for name, spec in SPECS.items()}
    assert supervisor_limits(p).limb_length == 0.0            # the defaults: no limb, the rule off
    limits = supervisor_limits({**p, 'limb_length': 0.82008})
    assert limits.limb_hip == (0.25, 0.84, 1.2) and limits.limb_max_compression > 0
    with pytest.raises(rc.ParameterError, match="parameter 'limb_length_tolerance'") as err:
        supervisor_limits({**p, 'limb_length': 0.82008, 'limb_length_tolerance': 0.0})
    assert err.value.field == 'limb_length_tolerance'
    with pytest.raises(rc.ParameterError, match="parameter 'limb_max_compression'"):
        supervisor_limits({**p, 'limb_length': 0.82008, 'limb_max_compression': 0.0})
