"""Every fault ends in braked drums with the expected reason, over the real graph.

Each case starts supervisor, controller and driver as processes (lockstep
1 kHz, the limb moving at ~15 mm/s), injects one fault at t = 1.5 s simulated
time and checks the outcome table of cdlr_experiments.fault_benchmark.SCENARIOS:
who stops, with which reason, how far the limb moves after the fault
(simulation truth) and, in some cases, that a recorder bag of the run is
complete. Timings are in simulated time (deterministic up to DDS ordering);
wall-clock latencies go to the benchmark (python -m cdlr_experiments.fault_benchmark),
never into assertions.
"""
import pytest

from cdlr_driver.faults import FaultModel
from cdlr_experiments.fault_benchmark import SCENARIOS, run_fault

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]

RECORDED = {'cable_break', 'nan_tensions', 'garbage_command', 'controller_killed'}
# Displacement bound (mm) after the fault. A broken cable is physics, not control: even a zero-delay
# brake lets the mass swing on the remaining cables, so the cable break is held to that bound instead.
DEFAULT_DISPLACEMENT_MM = 5.0


# Two classes, so that pytest-xdist (--dist loadscope) runs the halves on two workers: faults of the
# robot and its sensors, and faults of the graph's peers and inputs.
ROBOT_FAULTS = [n for n, sc in SCENARIOS.items() if sc.kind in ('param', 'trajectory')]
GRAPH_FAULTS = [n for n in SCENARIOS if n not in ROBOT_FAULTS]


class TestFaultsOfTheRobotAndItsSensors:
    @pytest.mark.parametrize('name', ROBOT_FAULTS)
    def test_fault_ends_as_expected(self, name, domain_id, tmp_path):
        check_fault_ends_as_expected(name, domain_id, tmp_path)


class TestFaultsOfThePeersAndInputs:
    @pytest.mark.parametrize('name', GRAPH_FAULTS)
    def test_fault_ends_as_expected(self, name, domain_id, tmp_path):
        check_fault_ends_as_expected(name, domain_id, tmp_path)

    def test_a_second_commander_brakes_a_composed_driver_too(self, domain_id, tmp_path):
        """Composed, the driver takes its commands from its own process (cdlr_common.inprocess) and never
        applies the intruder's; its count of the graph's command publishers still brakes and names it."""
        r = run_fault('second_commander', domain_id, str(tmp_path), compose=True)
        assert r.braked and 'multiple_commanders' in r.driver_reasons, r.logs
        named = ' '.join(r.shared_input_publishers.get('multiple_commanders', []))
        assert '/cdlr_test_probe (gid ' in named and '/cdlr_fsmva (gid ' in named, (named, r.logs)
        assert r.displacement_mm is not None and r.displacement_mm < DEFAULT_DISPLACEMENT_MM
        assert set(r.exit_codes.values()) == {0}, r.exit_codes


def test_the_two_classes_run_every_scenario():
    assert sorted(ROBOT_FAULTS + GRAPH_FAULTS) == sorted(SCENARIOS) and ROBOT_FAULTS and GRAPH_FAULTS


def check_fault_ends_as_expected(name, domain_id, tmp_path):
    sc = SCENARIOS[name]
    r = run_fault(name, domain_id, str(tmp_path), record=name in RECORDED)
    summary = (f'{name}: braked {r.braked} after {r.fault_to_brake_ms} ms sim ({r.fault_to_brake_wall_ms} ms wall), '
               f'displacement {r.displacement_mm} mm (ideal brake {r.ideal_brake_displacement_mm}), '
               f'tracking {r.tracking_error_mm} mm, supervisor {r.supervisor_stop!r} ({r.supervisor_detail}), '
               f'driver {r.driver_reasons}, rejected {r.rejected}, supervisor rejected {r.supervisor_rejected}')
    print(summary)
    problems = r.ok(sc)
    assert not problems, f'{problems}\n{summary}\n{r.logs}'
    if r.braked:
        # how far the limb moves after the fault: drums locked, it stays put
        assert r.displacement_mm is not None, summary
        if name == 'cable_break':
            # the real stop adds (almost) nothing to what an ideal brake at the same pose would allow
            assert r.ideal_brake_displacement_mm > 5.0, summary
            assert r.displacement_mm < 1.2 * r.ideal_brake_displacement_mm + 1.0, summary
        else:
            assert r.displacement_mm < DEFAULT_DISPLACEMENT_MM, summary
    else:
        # no stop: the limb keeps following its path as if nothing happened
        assert r.tracking_error_mm is not None and r.tracking_error_mm < 5.0, summary
    if sc.brakes:
        # simulated time from the fault to the drums locked (a silent peer stops the simulated time)
        assert r.fault_to_brake_ms is not None and -1.0 <= r.fault_to_brake_ms < 600.0, summary
    # the motors never see more than the drive's limit (30 N m)
    assert r.max_applied_torque <= 30.0 + 1e-9, summary
    if name == 'garbage_command':
        rej = r.rejected
        assert rej['command_nonfinite'] > 0 and rej['command_out_of_range'] > 0, summary
        assert rej['command_size'] > 0 and rej['command_names'] > 0, summary
        assert r.saturated_commands == 0, summary
    if name == 'burst_driver_inputs':
        assert r.rejected['command_names'] > 0 and r.rejected['command_size'] > 0, summary
    if name in ('second_commander', 'burst_driver_inputs'):
        # the stop names the intruder (the test's probe node) beside the graph's own commander
        named = ' '.join(r.shared_input_publishers.get('multiple_commanders', []))
        assert '/cdlr_test_probe (gid ' in named and '/cdlr_fsmva (gid ' in named, (named, summary)
    if name == 'burst_supervisor_inputs':
        assert sum(r.supervisor_rejected.values()) > 0, summary
    if r.bag is not None:
        counts, steps = r.bag['counts'], r.bag['steps']
        # every control-rate sample of the run is in the bag, readable, in order, up to and after the brake
        assert r.bag['complete'], r.bag
        # the supervisor answers every sample (the controller skips those it rejects, e.g. NaN tensions)
        assert counts.get('/cdlr/safety/index', 0) >= steps - 1, (counts, steps)



def test_fault_model_validation_and_effects():
    """The ROS-free fault models: NaN burst window, freezes, occlusion, bad target refused."""
    import numpy as np
    f = FaultModel()
    with pytest.raises(ValueError, match='fault.nan_burst'):
        f.set('nan_burst', 'motor', 0.0)
    f.set('nan_burst_duration', 0.01, 0.0)
    f.set('nan_burst', 'tensions', 1.0)
    assert np.all(np.isnan(f.tensions(np.ones(4), 1.005)))
    assert np.all(f.tensions(np.ones(4), 1.02) == 1.0)        # the burst is over
    f.set('encoder_freeze', True, 2.0)
    th, om = f.encoders(np.ones(4), np.zeros(4), 2.0)
    th2, _ = f.encoders(np.full(4, 5.0), np.ones(4), 2.1)
    assert np.all(th2 == th)
    f.set('tracker_freeze', True, 2.0)
    out = f.tracker([(1.0, np.array([1.0, 2.0, 3.0])), (1.005, np.array([1.1, 2.0, 3.0]))], 2.0)
    assert np.all(out[1][1] == out[0][1]) and out[1][0] == 1.005
    f.set('tracker_occlusion', True, 2.0)
    assert f.tracker([(1.0, np.zeros(3))], 2.0) == []
    assert 'tracker_occlusion' in f.active() and 'encoder_freeze' in f.active()
