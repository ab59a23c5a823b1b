"""The true robot's hardware effects: independent checks of each (spec fidelity.md, issue 11)."""
import json
import math
import os

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cdlr_model.config import ConfigError, default_config
from cdlr_model.pulleys import PulleySet, pulley_frames, pulley_geometry, pulley_lengths
from cdlr_sim import plant as plant_module
from cdlr_sim.fidelity import BLOCKS, SPECS, draw_true_robot, load_hardware
from cdlr_sim.plant import Plant, drum_friction, pulley_efficiency_factor
from cdlr_sim.robot import SimulatedRobot
from cdlr_sim.sensors import SensorSuite

E1_START = np.array([0.25, 0.84, 0.37992])
HERE = os.path.dirname(__file__)


def true_plant(hw, seed=3, P0=E1_START, **kw):
    cfg = default_config()
    tr = draw_true_robot(cfg, hw, seed)
    return Plant(tr.config, P0, servo_velocity_gain=kw.pop('servo_velocity_gain', 1.2), hardware=tr, **kw)


# ------------------------------------------------------------------------------ ideal = today
def test_ideal_plant_generates_exactly_the_code_it_had_before_the_effects():
    """Bit for bit: the ideal variants' generated source equals the pre-fidelity generator's (stored)."""
    with open(os.path.join(HERE, 'data', 'ideal_plant_sources.json'), encoding='utf-8') as f:
        old = json.load(f)
    for locked in (False, True):
        for servo in (False, True):
            for el in (False, True):
                for co in (False, True):
                    src = plant_module._generate_advance(locked, servo, plant_module._Opts(elastic=el, coulomb=co))
                    assert src == old[f'{locked}{servo}{el}{co}']
    for el in (False, True):
        assert plant_module._generate_forces(plant_module._Opts(elastic=el)) == old[f'forces{el}']


def test_ideal_preset_is_no_true_robot_and_the_ideal_plant():
    hw = load_hardware('ideal')
    assert not hw.any_on
    robot = SimulatedRobot(default_config(), E1_START, hardware=hw, servo_velocity_gain=1.2)
    assert robot.true_robot is None and robot.plant._ideal and robot.delay == 0.0


# ------------------------------------------------------------------------------ pulleys
def _random_poses(n=50, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0.05, 0.45, n), rng.uniform(0.2, 1.5, n), rng.uniform(0.3, 0.7, n)])


@pytest.mark.parametrize('entry', [[0, 0, 1], [0, 0, -1], [1, 0, 0], [0.3, -0.5, 0.8]])
def test_pulley_model_tends_to_the_point_model(entry):
    cfg = default_config()
    frames = np.repeat(pulley_frames(entry), 4, axis=0)
    P = _random_poses()
    L0 = np.linalg.norm(cfg.pulleys[None] - P[:, None], axis=2)
    u0 = (cfg.pulleys[None] - P[:, None]) / L0[..., None]
    errs = []
    for rp in (1e-2, 1e-3, 1e-4):
        L, u, _ = pulley_geometry(cfg.pulleys, frames, rp, P)
        errs.append(np.max(np.abs(L - L0)))
        assert np.max(np.abs(u - u0)) < 3 * rp / 0.3
    assert errs[1] < errs[0] / 5 and errs[2] < errs[1] / 5      # O(r_p)
    L, u, _ = pulley_geometry(cfg.pulleys, frames, 0.0, P)
    np.testing.assert_allclose(L, L0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(u, u0, rtol=0, atol=1e-12)


@pytest.mark.parametrize('entry', [[0, 0, 1], [1, 0, 0], [0.3, -0.5, 0.8]])
def test_pulley_direction_is_minus_the_gradient_of_the_length(entry):
    cfg = default_config()
    frames = np.repeat(pulley_frames(entry), 4, axis=0)
    for P in _random_poses(20, 1):
        _, u, _ = pulley_geometry(cfg.pulleys, frames, 0.025, P)
        grad = np.empty((4, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = 1e-6
            grad[:, j] = (pulley_lengths(cfg.pulleys, frames, 0.025, P + e)
                          - pulley_lengths(cfg.pulleys, frames, 0.025, P - e)) / 2e-6
        np.testing.assert_allclose(-u, grad, atol=1e-8)
        np.testing.assert_allclose(np.linalg.norm(u, axis=1), 1.0, atol=1e-12)


def test_pulley_wrap_angle_equals_the_published_formula():
    """CASPR / WireX: beta = acos(l_f / BM) + acos(b_z / BM) where b_xy > r_p."""
    cfg = default_config()
    frames = np.repeat(pulley_frames([0, 0, 1]), 4, axis=0)
    rp = 0.025
    for P in _random_poses(20, 2):
        L, _, beta = pulley_geometry(cfg.pulleys, frames, rp, P)
        for i in range(4):
            b = P - cfg.pulleys[i]
            bxy = math.hypot(b[0], b[1])
            BM = math.hypot(bxy - rp, b[2])
            lf = math.sqrt(BM * BM - rp * rp)
            ref = math.acos(lf / BM) + math.acos(b[2] / BM)
            assert beta[i] == pytest.approx(ref, abs=1e-12)
            assert L[i] == pytest.approx(rp * ref + lf, abs=1e-12)


@pytest.mark.parametrize('entry', [[0, 0, 1], [0.3, -0.5, 0.8]])
@pytest.mark.parametrize('rp', [0.0, 0.025, [0.02, 0.025, 0.03, 0.035]])
def test_one_pose_pulley_geometry_equals_the_vectorised_one(entry, rp):
    """PulleySet (plain floats, the control loop's path) against pulley_geometry, pose by pose."""
    cfg = default_config()
    frames = np.repeat(pulley_frames(entry), 4, axis=0)
    one = PulleySet(cfg.pulleys, frames, rp)
    for P in _random_poses(30, 5):
        L, u, beta = pulley_geometry(cfg.pulleys, frames, rp, P)
        L1, u1, beta1 = one.geometry(*P.tolist())
        assert np.allclose(L1, L, rtol=0, atol=1e-14) and np.allclose(u1, u, rtol=0, atol=1e-14)
        assert np.allclose(beta1, beta, rtol=0, atol=1e-14)


def test_plant_with_pulleys_uses_the_pulley_lengths_and_starts_in_equilibrium():
    hw = load_hardware('ideal', {'pulleys': {'enabled': True}})
    plant = true_plant(hw)
    L, u = plant.geometry(E1_START)
    np.testing.assert_allclose(L, pulley_lengths(plant.pulleys, plant.hardware.pulley_frames, 0.025, E1_START))
    force = u.T @ plant.tensions + plant.mass * plant.config.gravity_vector
    assert np.linalg.norm(force) < 1e-8
    P0 = plant.state.P
    hold = plant.holding_torque()
    for _ in range(200):
        plant.step(1e-3, hold, [0.0] * 4)
    assert np.linalg.norm(plant.state.P - P0) < 1e-6


# ------------------------------------------------------------------------------ friction
def test_drum_friction_has_the_stribeck_shape():
    w = np.linspace(-2, 2, 4001)
    f = drum_friction(w, 0.25, 1.5, 0.05, 0.01, 0.005)
    np.testing.assert_allclose(f, -f[::-1], atol=1e-15)                 # odd
    assert np.all(np.sign(f[w != 0]) == np.sign(w[w != 0]))            # opposes motion
    k = int(np.argmax(f))
    assert 0.005 < w[k] < 0.06 and f[k] > 0.30                         # stiction peak near w_s
    # past the peak it falls toward tau_c, then rises with the viscous slope
    assert drum_friction(0.3, 0.25, 1.5, 0.05, 0.01, 0.0) == pytest.approx(0.25, rel=1e-6)
    assert drum_friction(2.0, 0.25, 1.5, 0.05, 0.01, 0.005) == pytest.approx(0.26, rel=1e-4)


def test_pulley_efficiency_biases_the_drum_side_tension_by_the_direction_of_motion():
    assert pulley_efficiency_factor(0.05, 0.98, 1, 0.001) == pytest.approx(1 / 0.98, rel=1e-12)
    assert pulley_efficiency_factor(-0.05, 0.98, 1, 0.001) == pytest.approx(0.98, rel=1e-12)
    assert pulley_efficiency_factor(0.0, 0.98, 2, 0.001) == 1.0
    # in the plant: winding in (drum faster than the cable) reads high on the load cell, paying out low
    hw = load_hardware('ideal', {'friction': {'enabled': True}})
    plant = true_plant(hw)
    ratios = []
    for vref in (1.0, -1.0):
        p = true_plant(hw)
        hold = p.holding_torque()
        for _ in range(150):
            p.step(1e-3, hold, [vref] * 4)
        ratios.append(p.drum_tensions / p.tensions)
    assert np.all(ratios[0] > 1.0 / 0.98 - 1e-3) and np.all(ratios[1] < 0.98 + 1e-3)
    assert plant.tensions[0] > 0


def test_friction_loop_of_a_drum_driven_back_and_forth():
    """Torque vs speed of a drum driven sinusoidally (brake-free, cable slack-free): the Stribeck loop."""
    hw = load_hardware('ideal', {'friction': {'enabled': True, 'coulomb_spread': 0.0}})
    plant = true_plant(hw)
    hold = plant.holding_torque()
    w_ref, fric = [], []
    for k in range(2000):
        v = 0.5 * math.sin(2 * math.pi * k / 1000)
        plant.step(1e-3, hold, [v] * 4)
        w = plant.state.omega[0]
        w_ref.append(w)
        fric.append(float(drum_friction(w, 0.25, 1.5, 0.05, 0.04, 0.005)))
    w_ref, fric = np.array(w_ref), np.array(fric)
    moving = np.abs(w_ref) > 0.2
    assert np.all(np.abs(fric[moving]) > 0.24) and np.all(np.abs(fric[moving]) < 0.3)
    assert np.all(np.sign(fric[moving]) == np.sign(w_ref[moving]))


# ------------------------------------------------------------------------------ rope (SLS)
def test_sls_element_relaxes_from_k_plus_km_to_k_with_tau_m():
    hw = load_hardware('ideal', {'rope': {'enabled': True}})
    plant = true_plant(hw)
    o = plant._opts
    assert o.sls
    tau_m = hw['rope']['sls_time']
    ratio = hw['rope']['sls_stiffness_ratio']
    y = plant.full_state.copy()
    # a sudden extra stretch of cable 0 (its drum turned out by 1 mm / r), Maxwell arm not yet relaxed
    y[6] -= 1e-3 / plant.radii[0]
    L, _ = plant.geometry(y[:3])
    l = plant.reference_lengths - plant.radii * y[6:10]
    s, z0 = L[0] - l[0], y[14]
    k = plant.config.cable_ea / l[0]
    sol = solve_ivp(lambda t, zz: [(s - zz[0]) / tau_m], (0, 3 * tau_m), [z0], t_eval=[0, tau_m, 3 * tau_m],
                    rtol=1e-10, atol=1e-14)
    T = k * s + ratio * k * (s - sol.y[0])
    expect = k * s + ratio * k * (s - z0) * np.exp(-sol.t / tau_m)
    np.testing.assert_allclose(T, expect, rtol=1e-8)
    # the derivative of the plant agrees with the SLS law
    assert plant.derivatives_full(0.0, y)[14] == pytest.approx((s - z0) / tau_m, rel=1e-12)
    assert plant.config.cable_ea == pytest.approx(1.12e5)


# ------------------------------------------------------------------------------ the drive's encoder
def _held_torque_spread(counts, duration=0.2):
    """Std over the run of the applied torques of drums turning slowly (0.05 rad/s) at the holding torque."""
    plant = true_plant(load_hardware('realistic', {'drive': {'encoder_counts_per_rev': counts}}))
    torque, out = plant.holding_torque(), []
    for _ in range(int(round(duration / 1e-3))):
        plant.step(1e-3, torque, np.array([0.05, -0.05, 0.05, -0.05]))
        out.append(plant.applied_torque.copy())
    return plant, float(np.std(np.array(out), axis=0).max())


def test_drive_encoder_resolution_zero_is_the_robots_encoder():
    a, spread_a = _held_torque_spread(0)
    b, spread_b = _held_torque_spread(2000)          # robot.yaml's encoder_counts_per_rev
    assert a.config.sensors.encoder_counts_per_rev == 2000
    assert np.array_equal(a.full_state, b.full_state) and spread_a == spread_b


def test_a_finer_drive_encoder_quiets_the_velocity_loop_at_hold():
    # each count flip kicks the velocity loop by K_v Q (N m s): a 64x finer encoder, far smaller torque spread
    _, coarse = _held_torque_spread(0)
    _, fine = _held_torque_spread(131072)
    assert fine < 0.5 * coarse


# ------------------------------------------------------------------------------ the stepper vs solve_ivp
def test_realistic_stepper_matches_solve_ivp_of_the_readable_equations():
    """Every continuous effect on (the encoder velocity loop off: it is discrete)."""
    hw = load_hardware('realistic', {'drive': {'encoder_velocity': False}})
    plant = true_plant(hw)
    torque = plant.holding_torque() + np.array([0.05, -0.03, 0.02, 0.0])
    vref = np.array([0.2, -0.1, 0.05, 0.0])
    x0 = plant.full_state
    T_end = 0.1
    for _ in range(int(round(T_end / 1e-3))):
        plant.step(1e-3, torque, vref)
    # ripple and pulley efficiency are held per substep in the stepper: compare to that accuracy
    sol = solve_ivp(lambda t, x: plant.derivatives_full(t, x, torque, velocity_reference=vref), (0, T_end), x0,
                    method='DOP853', rtol=1e-10, atol=1e-12)
    xe = sol.y[:, -1]
    got = plant.full_state
    assert np.max(np.abs(got[0:3] - xe[0:3])) < 2e-7
    assert np.max(np.abs(got[6:10] - xe[6:10])) < 1e-5


# ------------------------------------------------------------------------------ seeds
def test_true_robot_draw_is_reproducible_and_blocks_are_independent():
    cfg = default_config()
    a = draw_true_robot(cfg, load_hardware('realistic'), 7)
    b = draw_true_robot(cfg, load_hardware('realistic'), 7)
    c = draw_true_robot(cfg, load_hardware('realistic'), 8)
    for name in ('reference_lengths', 'drum_radii', 'coulomb', 'kt', 'load_cell_offset', 'tracker_offset'):
        assert np.array_equal(getattr(a, name), getattr(b, name))
        assert not np.array_equal(getattr(a, name), getattr(c, name))
    assert np.array_equal(a.config.pulleys, b.config.pulleys)
    d = draw_true_robot(cfg, load_hardware('realistic', {'friction': {'enabled': False},
                                                         'drive': {'enabled': False}}), 7)
    assert np.array_equal(a.drum_radii, d.drum_radii) and np.array_equal(a.load_cell_gain, d.load_cell_gain)
    assert d.coulomb is None and np.all(d.kt == 1.0)


def test_realistic_closed_robot_runs_are_bit_for_bit_reproducible():
    def run():
        robot = SimulatedRobot(default_config(), E1_START, hardware=load_hardware('realistic'), hardware_seed=2,
                               seed=5, servo_velocity_gain=1.2)
        hold = robot.holding_torque()
        out = []
        for k in range(60):
            r = robot.sample(k * 1e-3)
            out.append(np.concatenate([r.theta, r.omega, r.tensions]))
            robot.step(1e-3, hold, [0.01, 0, 0, 0])
        return np.array(out), robot.state.P
    a, pa = run()
    b, pb = run()
    assert np.array_equal(a, b) and np.array_equal(pa, pb)


def test_command_delay_applies_each_command_late():
    hw = load_hardware('ideal', {'drive': {'enabled': True, 'encoder_velocity': False, 'current_lag': 0.0,
                                           'torque_constant_error': 0.0, 'ripple_amplitude': 0.0,
                                           'command_delay': 0.0015}})
    robot = SimulatedRobot(default_config(), E1_START, hardware=hw, servo_velocity_gain=0.0)
    hold = robot.holding_torque()
    robot.step(1e-3, hold + 1.0, None)
    np.testing.assert_allclose(robot.applied_torque, robot.plant.initial_torques, atol=1e-12)  # not yet
    robot.step(1e-3, hold + 1.0, None)
    np.testing.assert_allclose(robot.applied_torque, hold + 1.0, atol=1e-12)                   # arrived at 1.5 ms


# ------------------------------------------------------------------------------ sensors
def test_sensor_calibration_errors_are_applied():
    cfg = default_config()
    tr = draw_true_robot(cfg, load_hardware('ideal', {'sensors': {'enabled': True}}), 4)
    s = SensorSuite(cfg, 0, sensors=cfg.sensors.__class__(tension_noise_std=0.0, tracker_noise_std=0.0,
                                                          tracker_dropout_probability=0.0, tracker_latency=0.0),
                    true_robot=tr)
    T = np.array([50.0, 60.0, 70.0, 80.0])
    np.testing.assert_allclose(s.load_cells.sample(10.0, T), tr.load_cell_gain * T + tr.load_cell_offset
                               + 10.0 * tr.load_cell_drift)
    assert np.all(np.abs(tr.load_cell_gain - 1) <= 0.01) and np.all(np.abs(tr.load_cell_offset) <= 2.0)
    P = np.array([0.3, 0.7, 0.45])
    s.tracker.push(0.0, P)
    (_, Pm), = s.tracker.pop_due(0.0)
    c = tr.tracker_centre
    np.testing.assert_allclose(Pm, c + tr.tracker_rotation @ (P - c) + tr.tracker_offset, atol=1e-15)
    assert 0 < np.linalg.norm(Pm - P) < 0.01


# ------------------------------------------------------------------------------ validation
def _bad_value(spec):
    if spec.kind == 'bool':
        return 'yes'
    if spec.kind == 'vector':
        return [1.0, 2.0]
    if spec.hi is not None:
        return spec.hi * 2 + 1
    return -1.0


@pytest.mark.parametrize('block', BLOCKS)
def test_every_hardware_parameter_is_validated_naming_it(block):
    for spec in SPECS[block]:
        with pytest.raises(ConfigError) as err:
            load_hardware('realistic', {block: {spec.name: _bad_value(spec)}})
        assert str(err.value).startswith(f'hardware.{block}.{spec.name} = '), str(err.value)
        assert err.value.field == f'hardware.{block}.{spec.name}'


def test_unknown_hardware_keys_and_presets_are_named():
    with pytest.raises(ConfigError, match="hardware_overrides: friction: unknown key 'colomb'; known: "):
        load_hardware('realistic', {'friction': {'colomb': 0.1}})
    with pytest.raises(ConfigError, match="hardware_overrides: unknown key 'ropes' at the top level"):
        load_hardware('realistic', {'ropes': {}})
    with pytest.raises(ConfigError, match=r"hardware = 'real': expected one of \['ideal', 'realistic'\]"):
        load_hardware('real')
    with pytest.raises(ConfigError, match='hardware_seed = -1'):
        draw_true_robot(default_config(), load_hardware('realistic'), -1)


def test_friction_too_sharp_for_the_substep_is_refused():
    with pytest.raises(ValueError, match='hardware.friction.smoothing_velocity = 0.001: too sharp'):
        true_plant(load_hardware('realistic', {'friction': {'smoothing_velocity': 0.001}}))


def test_driver_parameters_name_the_bad_hardware_or_leg_value():
    import cdlr_common as rc
    from cdlr_sim.patient_params import hardware_from_params, patient_from_params
    with pytest.raises(rc.ParameterError, match="parameter 'hardware_overrides': hardware_overrides: unknown key"):
        hardware_from_params({'hardware': 'realistic', 'hardware_overrides': '{frictionn: {enabled: false}}'})
    with pytest.raises(rc.ParameterError, match="parameter 'hardware_overrides': hardware.rope.sls_time = 0"):
        hardware_from_params({'hardware': 'realistic', 'hardware_overrides': '{rope: {sls_time: 0}}'})
    with pytest.raises(rc.ParameterError, match="parameter 'hardware_overrides' = '.1, 2.': expected a YAML mapping"):
        hardware_from_params({'hardware': 'realistic', 'hardware_overrides': '[1, 2]'})
    with pytest.raises(rc.ParameterError, match="parameter 'patient_leg': patient_leg.behaviour = 'angry'"):
        patient_from_params({'patient_type': 'leg', 'patient_leg': '{behaviour: angry}'})
    leg = patient_from_params({'patient_type': 'leg', 'patient_leg': '{variant: human, behaviour: spastic}'})
    assert leg.n == 3 and leg.p['behaviour'] == 'spastic'
