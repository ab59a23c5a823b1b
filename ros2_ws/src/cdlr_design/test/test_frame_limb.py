"""The frame objectives with the cuff on a limb hinged at a hip (cdlr_design.frame 'limb_s_min' and
'limb_floor', cdlr_design.frame_limb) against cdlr_model.limb_statics, cdlr_safety.index.SafetyEvaluator
and cdlr_sim.limb_load."""
import json

import numpy as np
import pytest

from cdlr_design import cli, frame, frame_limb
from cdlr_model.config import default_config
from cdlr_model.limb_statics import limb_tensions_at
from cdlr_safety.index import SafetyEvaluator

RNG = np.random.default_rng(18)


@pytest.fixture(autouse=True)
def _private_cache(monkeypatch, tmp_path):
    monkeypatch.setenv('CDLR_CACHE_DIR', str(tmp_path / 'cache'))


def _library_floor(cfg, task, limb):
    return limb_tensions_at(cfg, task.points, limb.hip, limb.length, limb.wrench, limb.floor,
                            t_min=min(limb.floor, cfg.tension_min))


def _limb_case(t_max, hip, length):
    """The robot with that T_max, E1 for the limb (30 points), its load at the 15 N floor, the design space."""
    base = default_config().with_changes(**{'tension.max': t_max})
    thigh, calf = (0.42327, 0.39681) if length is None else frame_limb.split_limb_length(length, 0.42327, 0.39681)
    task = frame.e1_task(30, hip=hip, l_thigh=thigh, l_calf=calf)
    return base, task, frame_limb.limb_load(task, base, min(15.0, t_max)), frame.FrameSpace(base, move_xy=True)


@pytest.mark.parametrize('t_max, hip, length', [(500.0, (0.25, 0.84, 1.2), None), (500.0, (0.25, 1.1, 1.1), 0.7),
                                                (25.0, (0.25, 0.84, 1.2), None), (14.0, (0.1, 0.7, 1.2), None)])
def test_highest_floor_equals_limb_statics_pose_by_pose(t_max, hip, length):
    base, task, limb, space = _limb_case(t_max, hip, length)
    b = space.bounds
    X = np.vstack([space.vector()[None], RNG.uniform(b[:, 0], b[:, 1], (4, space.dim))])
    ev = frame.FrameEvaluator(base, task.points, task.speeds, limb=limb)
    t = ev.limb_highest_floor(space.pulleys(X))
    obj = ev.objective('limb_floor', space.pulleys(X))
    for i, x in enumerate(X):
        cfg = space.config(x)
        r = _library_floor(cfg, task, limb)
        np.testing.assert_allclose(t[i], r.max_min_tension, rtol=1e-9, atol=1e-9)
        worst = np.min(np.where(np.isfinite(r.max_min_tension), r.max_min_tension, -t_max))
        assert obj[i] == pytest.approx(-worst + 100.0 * np.mean(~r.floor_met), rel=1e-9, abs=1e-9)
    if t_max == 500.0:
        assert np.all(t >= 15.0)
    else:
        assert np.any(t < limb.floor)            # the penalty is exercised


def test_degenerate_pose_and_guards():
    base = default_config()
    task = frame.e1_task(10)
    limb = frame_limb.limb_load(task, base)
    ev = frame.FrameEvaluator(base, task.points, task.speeds, limb=limb)
    t = ev.limb_highest_floor(base.pulleys[None], points=np.vstack([task.points[:2], limb.hip]),
                              wrench=limb.wrench[:3])
    assert np.all(np.isfinite(t[0, :2])) and np.isnan(t[0, 2])        # the cuff on the hip
    s, plan = ev.limb_s_struc(base.pulleys[None], points=np.vstack([task.points[:2], limb.hip]),
                              wrench=limb.wrench[:3])
    assert np.all(s[0, :2] > 0) and s[0, 2] == 0.0 and list(plan.floor_met[0]) == [True, True, False]
    assert plan.reason[0, 2] == 'degenerate'
    for name in frame.LIMB_OBJECTIVES:
        with pytest.raises(ValueError, match='no limb'):
            frame.FrameEvaluator(base, task.points).objective(name, base.pulleys[None])
    with pytest.raises(ValueError, match='elastic'):
        frame.FrameEvaluator(default_config(elastic_group='A'), task.points, limb=limb)
    with pytest.raises(ValueError, match='E1'):
        frame_limb.limb_load(frame.e2_task(10), base)


def test_limb_load_is_limb_load_wrench_on_the_task_path():
    from cdlr_model.trajectories import E1FlexionExtension
    from cdlr_sim.limb_load import e1_wrench, limb_model
    base = default_config()
    th, ca = frame_limb.split_limb_length(0.9, 0.42327, 0.39681)
    assert th + ca == pytest.approx(0.9) and th / ca == pytest.approx(0.42327 / 0.39681)
    task = frame.e1_task(25, hip=(0.2, 0.9, 1.3), l_thigh=th, l_calf=ca)
    _, V, A = E1FlexionExtension(x0=0.2, y0=0.9, z0=1.3, l_thigh=th, l_calf=ca).sample(task.times)
    np.testing.assert_allclose(task.velocities, V)
    np.testing.assert_allclose(task.accelerations, A)
    limb = frame_limb.limb_load(task, base)
    lm = limb_model({'hip': [0.2, 0.9, 1.3], 'thigh_length': th, 'shank_length': ca})
    np.testing.assert_allclose(limb.wrench, e1_wrench(lm, task.points, V, A, base.gravity))
    assert limb.length == pytest.approx(0.9) and limb.floor == frame.LIMB_FLOOR
    np.testing.assert_allclose(np.linalg.norm(task.points - limb.hip, axis=1), 0.9)


def test_optimiser_raises_the_worst_highest_floor_from_the_default_heights():
    base = default_config()
    task = frame.e1_task(30)
    limb = frame_limb.limb_load(task, base)
    space = frame.FrameSpace(base)
    st = frame_limb.optimise_frame(space, task, limb, 'limb_floor', optimizers=('pso',), seed=0,
                                   pso_kwargs=dict(n_particles=8, iters=6))
    res = st['results']['pso']
    assert res.objective < st['base_objective'] - 5.0        # N: the worst highest floor, 5 N higher at least
    ba = frame_limb.before_after(space, task, limb, res.best)
    assert ba['after']['highest_floor_min'] == pytest.approx(-res.objective, rel=1e-9)
    assert ba['before']['highest_floor_min'] == pytest.approx(-st['base_objective'], rel=1e-9)
    assert ba['before']['floor_met_share'] == 1.0 and ba['after']['floor_met_share'] == 1.0


@pytest.mark.parametrize('t_max, hip, length, constants', [
    (500.0, (0.25, 0.84, 1.2), None, 'fixed'), (500.0, (0.25, 1.1, 1.1), 0.7, 'fixed'),
    (25.0, (0.25, 0.84, 1.2), None, 'fixed'), (500.0, (0.1, 0.7, 1.2), None, 'own')])
def test_limb_s_min_equals_safety_evaluator_on_the_limb_plan_pose_by_pose(t_max, hip, length, constants):
    """The plan over designs x poses is limb_tensions_at design by design; S_struc of its tensions is
    SafetyEvaluator.evaluate's at the same tensions with the evaluator's constants; the objective."""
    base, task, limb, space = _limb_case(t_max, hip, length)
    b = space.bounds
    X = np.vstack([space.vector()[None], RNG.uniform(b[:, 0], b[:, 1], (3, space.dim))])
    ev = frame.FrameEvaluator(base, task.points, task.speeds, limb=limb, constants=constants)
    s, plan = ev.limb_s_struc(space.pulleys(X))
    obj = ev.objective('limb_s_min', space.pulleys(X))
    consts = ev.own_constants(space.pulleys(X)) if constants == 'own' else [ev.constants] * len(X)
    for i, x in enumerate(X):
        cfg = space.config(x)
        r = _library_floor(cfg, task, limb)
        np.testing.assert_allclose(plan.tensions[i], r.tensions, rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(plan.floor_met[i], r.floor_met)
        lib = SafetyEvaluator(cfg, tuple(consts[i])).evaluate(task.points, plan.tensions[i], task.speeds)
        np.testing.assert_allclose(s[i], lib.s_struc, rtol=1e-9, atol=1e-12)
        assert obj[i] == pytest.approx(-np.min(lib.s_struc) + 1.0 * np.mean(~r.floor_met), rel=1e-9, abs=1e-12)
    if t_max == 500.0:
        assert np.all(plan.floor_met) and np.all(s > 0)
    else:
        assert np.any(~plan.floor_met)                 # the penalty is exercised


def test_evaluate_tensions_equals_safety_evaluator_on_given_tensions():
    """Any tensions (slack, over T_max, NaN among them), with an elastic group and both signs."""
    for group, sign in (('A', 'physical'), ('B', 'paper'), ('none', None)):
        base = default_config(elastic_group=group)
        task = frame.e2_task(20)
        space = frame.FrameSpace(base, move_xy=True)
        b = space.bounds
        X = RNG.uniform(b[:, 0], b[:, 1], (3, space.dim))
        T = RNG.uniform(-5.0, 1.2 * base.tension_max, (3, len(task.points), 4))
        T[0, 3, 2] = np.nan
        ev = frame.FrameEvaluator(base, task.points, task.speeds, elastic_sign=sign)
        v = ev.evaluate_tensions(space.pulleys(X), T)
        assert np.isnan(v.cond).all() and not v.feasible[0, 3]
        for i, x in enumerate(X):
            cfg = space.config(x)
            lib = SafetyEvaluator(cfg, ev.constants, elastic_sign=sign).evaluate(task.points, T[i], task.speeds)
            np.testing.assert_allclose(v.s_struc[i], lib.s_struc, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(v.sigma_min[i], lib.sigma_min, rtol=1e-9)
        assert np.any(v.s_struc > 0) and np.any(v.s_struc == 0)


def test_optimiser_raises_s_struc_of_the_limb_plan_from_the_default_heights():
    base = default_config()
    task = frame.e1_task(30, hip=(0.25, 1.1, 1.2))
    limb = frame_limb.limb_load(task, base)
    space = frame.FrameSpace(base)
    st = frame_limb.optimise_frame(space, task, limb, optimizers=('pso',), seed=0,
                                   pso_kwargs=dict(n_particles=8, iters=6))
    res = st['results']['pso']
    assert res.objective < 1.02 * st['base_objective']        # S_struc min of the limb plan 2 % higher at least
    ba = frame_limb.before_after(space, task, limb, res.best)
    assert ba['after']['s_struc_min_yardstick'] == pytest.approx(-res.objective, rel=1e-9)
    assert ba['before']['s_struc_min'] == pytest.approx(-st['base_objective'], rel=1e-9)
    assert ba['before']['s_struc_min_yardstick'] == ba['before']['s_struc_min']
    assert ba['after']['floor_met_share'] == 1.0


def test_cli_limb_json_and_usage_errors(capsys):
    assert cli.main(['cdlr', '--task', 'e1', '--limb-length', '0.8', '--objective', 'limb_floor', '--samples', '20',
                     '--optimizer', 'pso', '--particles', '6', '--iters', '3', '--format', 'json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['objective'] <= out['base_objective'] and out['objective_name'] == 'limb_floor'
    assert out['limb']['length'] == pytest.approx(0.8) and out['penalty'] == 100.0
    assert out['task']['l_thigh'] + out['task']['l_calf'] == pytest.approx(0.8)
    assert set(out['limb']['before_after']) == {'before', 'after'}
    assert cli.main(['cdlr', '--task', 'e1', '--limb', '--samples', '20', '--optimizer', 'pso', '--particles', '6',
                     '--iters', '3', '--format', 'json']) == 0
    out = json.loads(capsys.readouterr().out)                 # --limb: limb_s_min by default
    assert out['objective_name'] == 'limb_s_min' and out['penalty'] == 1.0
    assert -out['objective'] == pytest.approx(out['limb']['before_after']['after']['s_struc_min_yardstick'])
    for argv in (['--objective', 'limb_floor'], ['--objective', 'limb_s_min'], ['--task', 'e2', '--limb'],
                 ['--limb', '--group', 'A']):
        with pytest.raises(SystemExit):
            cli.main(['cdlr', *argv, '--samples', '10', '--optimizer', 'pso', '--iters', '1'])
        assert '--limb' in capsys.readouterr().err
