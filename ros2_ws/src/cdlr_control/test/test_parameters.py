"""The controller's parameter table, and the fsmva node declaring and guarding it with the shared helpers.

The node tests build FsmvaNode in this process, in its own rclpy context with
discovery off (nothing on the machine sees it, it sees nothing), and talk to it
through rclpy's parameter API.
"""
import math
import re
import subprocess
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cdlr_control.admittance import ADMITTANCE_PARAMETERS, AdmittanceParams, validate_admittance_params
from cdlr_control.controller import (
    CONTROLLER_PARAMETERS,
    PARAMETERS,
    ControllerParams,
    FsmvaController,
    parameter_names,
    validate_controller_params,
)
from cdlr_control.sliding_mode import SLIDING_MODE_PARAMETERS, SlidingModeParams, validate_sliding_mode_params
from cdlr_model.config import default_config
from cdlr_model.validation import ParameterSpec, ValidationError


@pytest.fixture(scope='module')
def cfg():
    return default_config()


@pytest.fixture(scope='module')
def ctrl_defaults(cfg):
    return FsmvaController(cfg).get_parameters()


# ------------------------------------------------------------------ the table
def test_table_covers_every_parameter_once_with_a_description(ctrl_defaults):
    names = [s.name for s in PARAMETERS]
    assert len(names) == len(set(names))
    assert names == parameter_names() == list(ctrl_defaults)
    for spec in PARAMETERS:
        assert isinstance(spec, ParameterSpec)
        assert len(spec.description) > 10, spec.name


def test_table_defaults_are_the_library_defaults(cfg, ctrl_defaults):
    for spec in PARAMETERS:
        if spec.name == 'smc.servo_velocity_gain':
            assert spec.default is None                     # J_m K, resolved from the robot at start
            assert ctrl_defaults[spec.name] == pytest.approx(cfg.motor_inertia * 600.0)
            continue
        assert spec.check(spec.default) == ctrl_defaults[spec.name], spec.name
    # the module tables describe their dataclasses' defaults
    validate_controller_params(ControllerParams())
    validate_sliding_mode_params(SlidingModeParams())
    validate_admittance_params(AdmittanceParams())
    assert [s.name for s in CONTROLLER_PARAMETERS] == list(vars(ControllerParams()))
    assert [s.name for s in SLIDING_MODE_PARAMETERS] == list(vars(SlidingModeParams()))
    assert {s.name.split('.')[0] for s in ADMITTANCE_PARAMETERS} == set(vars(AdmittanceParams())) - {'kind'}


def test_static_parameters_are_the_ones_fixed_for_a_run():
    static = {s.name for s in PARAMETERS if not s.dynamic}
    assert static == {'control_rate', 'trajectory', 'trajectory_params', 'force_accel_cutoff',
                      'force_accel_source', 'force_filter_order', 'fk_iterations', 'admittance.initial_mode',
                      'smc.servo_split', 'smc.servo_velocity_gain', 'force_tare_time', 'pulley_kinematics',
                      'limb_length', 'limb_hip', 'limb_pretension_ramp', 'limb_home_at_start', 'limb_start',
                      'limb_start_margin', 'limb_start_dwell', 'limb_start_timeout', 'limb_start_ramp',
                      'limb_cuff_mass'}


def _outside(spec):
    """Values just outside the spec's range (none for an unbounded side)."""
    out = []
    if spec.lo is not None and math.isfinite(spec.lo):
        out.append(spec.lo if spec.lo_open else (spec.lo - 1 if spec.kind == 'integer' else spec.lo - 1e-3))
    if spec.hi is not None and math.isfinite(spec.hi):
        out.append(spec.hi if spec.hi_open else (spec.hi + 1 if spec.kind == 'integer' else spec.hi * 1.001 + 1e-3))
    return out


@pytest.mark.parametrize('spec', [s for s in PARAMETERS if s.kind in ('number', 'integer', 'axes') and not s.choices],
                         ids=lambda s: s.name)
def test_every_range_is_enforced_by_set_parameters_naming_the_parameter(cfg, spec):
    ctrl = FsmvaController(cfg)
    before = ctrl.get_parameters()
    for bad in _outside(spec) + ['text', float('nan')]:
        with pytest.raises(ValidationError, match=re.escape(spec.name)) as err:
            ctrl.set_parameters({spec.name: bad})
        assert str(err.value).startswith(spec.name)
    assert ctrl.get_parameters() == before


@pytest.mark.parametrize('spec', [s for s in PARAMETERS if s.choices], ids=lambda s: s.name)
def test_every_choice_is_enforced_naming_the_parameter(cfg, spec):
    ctrl = FsmvaController(cfg)
    with pytest.raises(ValidationError, match=re.escape(f'{spec.name} = ') + '.*expected one of'):
        ctrl.set_parameters({spec.name: 'no-such-choice'})


@settings(deadline=None, max_examples=60)
@given(st.sampled_from([s for s in PARAMETERS if s.dynamic and s.kind == 'number']),
       st.floats(allow_nan=False, allow_infinity=True))
def test_set_parameters_accepts_what_the_table_accepts(cfg, spec, value):
    ctrl = FsmvaController(cfg)
    try:
        spec.check(value)
        table_ok = True
    except ValidationError:
        table_ok = False
    try:
        ctrl.set_parameters({spec.name: value})
        accepted = True
    except ValueError:
        accepted = False
    assert table_ok or not accepted            # cross-field rules may refuse more, never less
    if accepted:
        assert ctrl.get_parameters()[spec.name] == value


def test_library_modules_do_not_import_rclpy():
    code = ('import sys, cdlr_control.controller, cdlr_control.presets, cdlr_model.validation, cdlr_model.config; '
            'sys.exit(1 if any(m.split(".")[0] in ("rclpy", "rcl_interfaces") for m in sys.modules) else 0)')
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0


# ------------------------------------------------------------------ the shared ROS helpers
def test_param_is_a_spec_and_names_the_parameter():
    import cdlr_common as rc
    p = rc.Param('control_rate', 1000.0, 'plant step and encoder rate (Hz)', lo=10.0, hi=10000.0)
    assert isinstance(p, ParameterSpec) and issubclass(rc.ParameterError, ValidationError)
    with pytest.raises(rc.ParameterError, match=re.escape("parameter 'control_rate' = -5.0: out of range "
                                                          '[10.0, 10000.0]')):
        p.check(-5.0)
    spec = PARAMETERS[parameter_names().index('smc.phi')]
    q = rc.Param.from_spec(spec, default=3.0)
    assert q.name == 'smc.phi' and q.default == 3.0 and q.lo == spec.lo and q.dynamic
    err = rc.parameter_error(ValidationError('admittance.dx_max = 0.0: out of range', 'admittance.dx_max'))
    assert str(err) == "parameter 'admittance.dx_max' = 0.0: out of range"
    assert str(rc.parameter_error(ValueError('boom'), 'x')) == "parameter 'x': boom"


def test_ros_value_conversions():
    from cdlr_common.params import ParameterError, from_ros, to_ros
    axes = PARAMETERS[parameter_names().index('admittance.M')]
    mapping = PARAMETERS[parameter_names().index('trajectory_params')]
    rate = PARAMETERS[parameter_names().index('control_rate')]
    assert to_ros(axes, (math.inf,) * 3) == [math.inf] * 3
    assert to_ros(mapping, {'a': [1, 2]}) == '{"a": [1, 2]}'
    assert from_ros(mapping, '{a: [1, 2]}') == {'a': [1, 2]} and from_ros(mapping, '') == {}
    assert from_ros(rate, 500) == 500.0 and isinstance(from_ros(rate, 500), float)
    with pytest.raises(ParameterError, match=r"^parameter 'trajectory_params': not valid YAML"):
        from_ros(mapping, '{a: [1, 2')
    with pytest.raises(ParameterError, match=r"^parameter 'trajectory_params' = '\[1, 2\]': expected a mapping"):
        from_ros(mapping, '[1, 2]')


def test_robot_overrides_with_an_unknown_key_name_the_parameter():
    import cdlr_common as rc
    with pytest.raises(rc.ParameterError, match=re.escape("parameter 'robot_overrides': unknown key 'cabel' at the "
                                                          'top level; known: analysis_external_force, cable, ')):
        rc.load_robot_config({'robot_config': '', 'robot_overrides': '{cabel: {diameter: 1}}'})
    with pytest.raises(rc.ParameterError, match=re.escape("parameter 'robot_overrides': cable: unknown key 'diam'")):
        rc.load_robot_config({'robot_config': '', 'robot_overrides': '{cable: {diam: 1}}'})
    with pytest.raises(rc.ParameterError, match=re.escape("parameter 'robot_overrides': ") + '.*cable.diameter = 1'):
        rc.load_robot_config({'robot_config': '', 'robot_overrides': '{cable: {diameter: 1}}'})
    assert rc.load_robot_config({'robot_config': '', 'robot_overrides': '{elastic_element: {group: A}}'}) \
        .elastic_group_name == 'A'


# ------------------------------------------------------------------ the node
@pytest.fixture
def make_node(monkeypatch):
    import rclpy
    from rclpy.parameter import Parameter

    from cdlr_control.fsmva_node import FsmvaNode
    ctx = rclpy.context.Context()
    with monkeypatch.context() as env:
        # read at init: this context discovers nothing and is discovered by nothing
        env.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
        rclpy.init(args=[], context=ctx)
    nodes = []

    def make(**params):
        node = FsmvaNode(context=ctx, use_global_arguments=False,
                         parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        nodes.append(node)
        return node
    yield make
    for node in nodes:
        node.destroy_node()
    ctx.try_shutdown()


def _set(node, **params):
    from rclpy.parameter import Parameter
    return node.set_parameters_atomically([Parameter(k, value=v) for k, v in params.items()])


def test_node_declares_every_controller_parameter_with_the_library_defaults(make_node, ctrl_defaults):
    node = make_node()
    for name, default in ctrl_defaults.items():
        value = node.get_parameter(name).value
        if isinstance(default, tuple):
            assert list(value) == list(default), name
        elif isinstance(default, dict):
            assert value == '{}', name
        else:
            assert value == default, name
    assert node.ctrl.get_parameters() == ctrl_defaults


def test_node_takes_lists_scalars_per_axis_and_mapping_text(make_node):
    node = make_node(**{'admittance.mode': 'custom', 'admittance.M': [50, 60, 70], 'admittance.B': 500,
                        'admittance.K': 2000.0, 'smc.phi': 3, 'trajectory': 'waypoints',
                        'trajectory_params': '{"times": [0, 4], "points": [[0.25, 0.84, 0.38], [0.3, 0.84, 0.45]]}'})
    adm = node.ctrl.adm_params
    assert adm.kind == 'fixed' and adm.M == (50.0, 60.0, 70.0) and adm.B == (500.0,) * 3 and adm.K == (2e3,) * 3
    assert node.ctrl.smc_params.phi == 3.0
    assert type(node.ctrl.trajectory).__name__ == 'WaypointTrajectory'
    assert node.ctrl.get_parameters()['trajectory_params']['times'] == [0, 4]


def test_preset_values_are_not_overridden_by_untouched_defaults(make_node):
    node = make_node(**{'admittance.mode': 'small'}, admittance_preset='recommended')
    assert node.ctrl.adm_params.K == (5e3,) * 3 and node.ctrl.adm_params.M == (125.0,) * 3


@pytest.mark.parametrize('params, message', [
    ({'admittance.mode': 'huge'}, "parameter 'admittance.mode' = 'huge': expected one of"),
    ({'smc.phi': -1.0}, "parameter 'smc.phi' = -1.0: out of range [0.0, inf)"),
    ({'admittance.M': [1.0, 2.0]}, "parameter 'admittance.M' = [1.0, 2.0]: expected a number or 3 numbers"),
    ({'force_filter_order': 3}, "parameter 'force_filter_order' = 3: expected one of [1, 2]"),
    ({'admittance.mode': 'variable', 'admittance.passive.alpha': 1e9}, "parameter 'admittance.passive.alpha' = "),
    ({'trajectory_params': '{times: [0, 4'}, "parameter 'trajectory_params': not valid YAML"),
    ({'trajectory_params': '{"speed": 2}'}, "parameter 'trajectory_params' = {'speed': 2}"),
    ({'status_rate': 0.0}, "parameter 'status_rate' = 0.0: out of range [0.1, 1000.0]"),
    ({'robot_overrides': '{cabel: {diameter: 1}}'}, "parameter 'robot_overrides': unknown key 'cabel' at the top "
                                                    'level; known: analysis_external_force, cable, '),
])
def test_node_refuses_to_start_naming_the_parameter(make_node, params, message):
    import cdlr_common as rc
    with pytest.raises(rc.ParameterError, match='^' + re.escape(message)):
        make_node(**params)


def test_node_refuses_the_old_name_admittance_naming_admittance_mode(make_node):
    import cdlr_common as rc
    with pytest.raises(rc.ParameterError, match=r"^parameter 'admittance': unknown parameter, renamed to "
                                                r"'admittance\.mode'"):
        make_node(admittance='small')
    node = make_node(**{'admittance.mode': 'variable'})
    assert node.ctrl.params.admittance == 'variable'
    # what ros2 param dump nests on the dots: no name may also be the prefix of another
    names = node.list_parameters([], 0).names
    assert 'admittance.mode' in names and not [a for a in names for b in names if b.startswith(a + '.')]


def test_node_applies_dynamic_changes_and_refuses_static_and_invalid_ones(make_node):
    node = make_node(**{'admittance.mode': 'small'})
    r = _set(node, **{'admittance.mode': 'medium'})
    assert r.successful and node.ctrl.params.admittance == 'medium'
    r = _set(node, **{'admittance.desired_force': [0.0, 0.0, 5.0], 'smc.phi': 2})
    assert r.successful
    assert node.ctrl.adm_params.desired_force == (0.0, 0.0, 5.0) and node.ctrl.smc_params.phi == 2.0
    for name, value in [('control_rate', 500.0), ('trajectory', 'e2'), ('force_filter_order', 1),
                        ('smc.servo_split', False), ('admittance.initial_mode', 'passive'), ('lockstep', True),
                        ('robot_overrides', '{}')]:
        r = _set(node, **{name: value})
        assert not r.successful and r.reason == f"parameter '{name}' cannot change while running", (name, r)
    before = node.ctrl.get_parameters()
    r = _set(node, **{'smc.phi': -1.0})
    assert not r.successful and r.reason.startswith("parameter 'smc.phi' = -1.0: out of range")
    r = _set(node, **{'admittance.mode': 'variable', 'admittance.passive.alpha': 1e9})
    assert not r.successful and r.reason.startswith("parameter 'admittance.passive.alpha' = ")
    r = _set(node, **{'smc.phi': 1.0, 'smc.inertia': 'huge'})              # all or nothing
    assert not r.successful and "'smc.inertia'" in r.reason
    assert node.ctrl.get_parameters() == before
