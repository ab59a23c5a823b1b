"""The driver's safety policy (cdlr_driver.core), without ROS: every driver-side fault behaviour in milliseconds.

The fault-injection tests (cdlr_experiments/test/test_fault_injection.py) prove the same behaviours
over DDS in minutes; these pin down the rules themselves, with injected clocks and publisher counts.
"""
import logging
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import settings as hyp_settings
from hypothesis import strategies as st

from cdlr_driver.core import DriverCore, DriverSettings, InputPublishers
from cdlr_model.config import default_config

S_STAR = default_config().estop_threshold       # the stop threshold of the packaged robot file
NAMES = ('motor_1', 'motor_2', 'motor_3', 'motor_4')
TAU_MAX = 30.0
HOLD = [3.0, 3.0, 3.0, 3.0]
GOOD = [1.0, 2.0, 3.0, 4.0]
PERIOD_NS = 1_000_000


class Harness:
    """A DriverCore with a fake monotonic clock, fake publisher counts and recorded side effects."""

    def __init__(self, **overrides):
        self.now = 0.0                       # monotonic s
        self.commanders = 1
        self.heartbeat_publishers = 1
        self.brake_messages = []
        self.logger = logging.getLogger('test_driver_core')
        self.settings = DriverSettings(motor_names=NAMES, motor_torque_limit=TAU_MAX, period_ns=PERIOD_NS,
                                       **{'brake_on_index_below': S_STAR, **overrides})
        self.core = DriverCore(self.settings, HOLD,
                               input_publishers=lambda: InputPublishers(self.commanders, self.heartbeat_publishers),
                               name_publishers=self.named,
                               publish_brake=self.brake_messages.append, logger=self.logger,
                               monotonic=lambda: self.now, wall_ns=lambda: int(self.now * 1e9))

    def named(self, reason):
        """What the shell's graph query answers: the publishers of the reason's topics, named."""
        self.name_queries = getattr(self, 'name_queries', 0) + 1
        return ['/cdlr/motor_command: /cdlr_fsmva (gid 01.0f)'] + \
            [f'/cdlr/motor_command: /intruder_{k} (gid 02.0{k})' for k in range(1, self.commanders)]

    def command(self, torque=GOOD, velocity=(), stamp_ns=None, names=NAMES):
        return self.core.motor_command(names, torque, velocity, self.core.t_ns if stamp_ns is None else stamp_ns)

    def start(self):
        """Both peers deliver their first valid message: the start-up holds are released."""
        assert self.command() is None
        self.core.heartbeat(0.5)
        return self

    def period(self):
        """One control period (simulated clock); the actuation, or None when the drums are locked."""
        # a wall clock is the shell's to read: here period k starts at k ms
        actuation = self.core.begin_period(None if self.settings.sim_clock else self.core.step_index * PERIOD_NS)
        self.core.end_period()
        self.core.sample_published()             # as the node does after each period
        return actuation

    @property
    def reasons(self):
        return set(self.core.brake.reasons)


def counts(core):
    return {k: v for k, v in core.rejected.items() if v}


# ---- start-up --------------------------------------------------------------
def test_startup_holds_are_released_by_the_first_valid_messages_and_are_not_stops(caplog):
    h = Harness()
    with caplog.at_level(logging.ERROR, logger='test_driver_core'):
        assert h.period() is None
        assert h.reasons == {'awaiting_first_command', 'awaiting_first_heartbeat'}
        assert not h.core.brake.stopped
        assert h.command(torque=[math.nan] * 4) == 'command_nonfinite'      # an invalid first message holds on
        assert 'awaiting_first_command' in h.reasons and not h.core.command_watchdog.armed
        assert h.command() is None
        assert h.reasons == {'awaiting_first_heartbeat'}
        h.core.heartbeat(0.5)
        assert h.reasons == set()
        actuation = h.period()
    assert actuation is not None and list(actuation.torque) == GOOD and actuation.velocity is None
    assert h.brake_messages == [False, False]          # each release is published, never a stop
    assert 'brake_wall_ns' not in h.core.stats.marks and not caplog.records


def test_startup_waits_for_no_heartbeat_when_the_heartbeat_watchdog_is_off():
    h = Harness(heartbeat_timeout=0.0)
    assert h.period() is None and h.reasons == {'awaiting_first_command'}
    h.command()
    assert h.period() is not None


def test_drums_are_held_not_driven_until_the_first_command():
    h = Harness()
    h.core.heartbeat(0.5)
    assert h.period() is None                  # drums held, not driven with the holding torque
    assert list(h.core.cmd_torque) == HOLD


# ---- command validation ------------------------------------------------------
INVALID_COMMANDS = [
    ('motor', dict(names=('motor_2', 'motor_1', 'motor_3', 'motor_4')), 'command_names'),
    ('motor', dict(names=('m1', 'm2', 'm3', 'm4')), 'command_names'),
    ('motor', dict(names=NAMES[:3], torque=GOOD[:3]), 'command_names'),
    ('motor', dict(torque=GOOD[:3]), 'command_size'),
    ('motor', dict(torque=GOOD + [0.0]), 'command_size'),
    ('motor', dict(velocity=[0.0, 0.0, 0.0]), 'command_size'),
    ('motor', dict(torque=[1.0, math.nan, 1.0, 1.0]), 'command_nonfinite'),
    ('motor', dict(torque=[1.0, 1.0, math.inf, 1.0]), 'command_nonfinite'),
    ('motor', dict(velocity=[0.0, 0.0, 0.0, -math.inf]), 'command_nonfinite'),
    ('motor', dict(torque=[1e9, 0.0, 0.0, 0.0]), 'command_out_of_range'),
    ('motor', dict(torque=[0.0, -60.001, 0.0, 0.0]), 'command_out_of_range'),
    ('motor', dict(velocity=[0.0, 200.5, 0.0, 0.0]), 'command_out_of_range'),
    ('motor', dict(velocity=[1e6, 0.0, 0.0, 0.0]), 'command_out_of_range'),
    ('torque', dict(torque=GOOD[:3]), 'command_size'),
    ('torque', dict(torque=[]), 'command_size'),
    ('torque', dict(torque=[math.nan] * 4), 'command_nonfinite'),
    ('torque', dict(torque=[-1e12, 0.0, 0.0, 0.0]), 'command_out_of_range'),
]


@pytest.mark.parametrize('topic,fields,reason', INVALID_COMMANDS)
def test_garbage_command_is_rejected_and_counted_by_reason(topic, fields, reason):
    h = Harness().start()
    before = h.period()
    if topic == 'motor':
        got = h.command(**fields)
    else:
        got = h.core.torque_command(fields['torque'])
    assert got == reason
    assert counts(h.core) == {reason: 1}
    after = h.period()
    assert list(after.torque) == list(before.torque) and after.velocity is None
    assert not h.core.brake.engaged and h.core.saturated_commands == 0


def test_valid_commands_set_torque_and_velocity_reference():
    h = Harness().start()
    assert h.command(torque=[5.0, 6.0, 7.0, 8.0], velocity=[0.1, -0.2, 200.0, 0.0]) is None
    a = h.period()
    assert list(a.torque) == [5.0, 6.0, 7.0, 8.0] and list(a.velocity) == [0.1, -0.2, 200.0, 0.0]
    assert h.core.torque_command([1.0, 1.0, 1.0, 1.0]) is None     # torque mode: no velocity reference
    a = h.period()
    assert list(a.torque) == [1.0] * 4 and a.velocity is None
    assert counts(h.core) == {}


@pytest.mark.parametrize('peak,saturated', [(30.0, False), (30.5, True), (45.0, True), (60.0, True)])
def test_torque_between_the_limit_and_the_reject_factor_is_accepted_and_counted_saturated(peak, saturated):
    h = Harness().start()
    assert h.command(torque=[0.0, -peak, 0.0, 0.0]) is None
    assert h.core.torque_command([peak, 0.0, 0.0, 0.0]) is None
    assert h.core.saturated_commands == (2 if saturated else 0)
    assert list(h.period().torque) == [peak, 0.0, 0.0, 0.0]     # the drive saturates, not the validation


def test_rejected_command_is_not_counted_saturated():
    h = Harness(sim_clock=True, lockstep=True).start()
    assert h.command(torque=[45.0, 0.0, 0.0, 0.0], velocity=[500.0, 0.0, 0.0, 0.0]) == 'command_out_of_range'
    h.command(stamp_ns=5_000_000)
    assert h.command(torque=[45.0, 0.0, 0.0, 0.0], stamp_ns=4_000_000) == 'late_command'
    assert h.core.saturated_commands == 0


def test_late_lockstep_command_is_rejected_and_counted():
    h = Harness(sim_clock=True, lockstep=True).start()
    assert h.command(torque=[2.0] * 4, stamp_ns=5_000_000) is None
    assert h.command(torque=[9.0] * 4, stamp_ns=4_000_000) == 'late_command'
    assert h.command(torque=[3.0] * 4, stamp_ns=5_000_000) is None     # the same sample again is not late
    assert counts(h.core) == {'late_command': 1}
    assert list(h.period().torque) == [3.0] * 4
    # without a stamp (torque_command) a command is never late; it counts for the current sample
    assert h.core.torque_command([4.0] * 4) is None and h.core.cmd_stamp_ns == h.core.t_ns


@pytest.mark.parametrize('sim_clock', [True, False])
def test_a_command_for_an_older_sample_is_rejected_outside_lockstep_too(sim_clock):
    """One controller answers its samples in order (DDS keeps a writer's order): an older stamp is a
    stale repeat or a second writer, and never overrides the newer command."""
    h = Harness(sim_clock=sim_clock, lockstep=False).start()
    assert h.command(torque=[2.0] * 4, stamp_ns=5_000_000) is None
    assert h.command(torque=[9.0] * 4, stamp_ns=4_000_000) == 'late_command'
    assert counts(h.core) == {'late_command': 1}
    assert list(h.period().torque) == [2.0] * 4


def test_non_finite_patient_force_is_rejected_and_counted():
    h = Harness()
    assert h.core.patient_force((0.0, 0.0, -10.0)) and list(h.core.external_patient_force) == [0.0, 0.0, -10.0]
    assert not h.core.patient_force((0.0, math.nan, 0.0))
    assert counts(h.core) == {'patient_force': 1} and list(h.core.external_patient_force) == [0.0, 0.0, -10.0]


# ---- watchdogs ---------------------------------------------------------------
def test_command_timeout_in_simulated_time_since_the_last_command(caplog):
    n = 20
    h = Harness(sim_clock=True, command_timeout=n * 1e-3, heartbeat_timeout=0.0).start()
    with caplog.at_level(logging.ERROR, logger='test_driver_core'):
        for k in range(n + 1):               # the command counts for the period it arrived in plus n more
            assert h.period() is not None, k
        assert h.period() is None
    assert h.reasons == {'command_timeout'} and h.core.brake.stopped
    assert h.core.brake.reasons['command_timeout'].value == pytest.approx((n + 1) * 1e-3)
    assert h.brake_messages == [True]
    assert [r.getMessage().split(' (')[0] for r in caplog.records] == ['BRAKE engaged: command_timeout']
    assert 'brake_wall_ns' in h.core.stats.marks and 'brake_command_timeout_wall_ns' in h.core.stats.marks
    # latched: a fresh command does not release it, only a reset does
    h.command()
    assert h.period() is None
    assert h.core.reset()[0] and h.period() is not None


def test_a_command_each_period_keeps_the_command_watchdog_quiet():
    for sim_clock in (False, True):
        h = Harness(sim_clock=sim_clock, command_timeout=1e-3, heartbeat_timeout=0.0).start()
        for _ in range(100):
            h.command()
            h.now += 1e-3
            assert h.period() is not None


def test_wall_command_timeout_counts_wall_seconds_not_the_drivers_periods():
    """The loop runs below 1 kHz: a slow period must not stretch the timeout (it did in periods)."""
    h = Harness(command_timeout=0.05, heartbeat_timeout=0.0).start()
    h.period()                                     # sample 1 out at t = 0: the controller owes a command
    h.now = 0.05
    assert h.period() is not None                  # exactly the timeout: still fresh
    h.now = 0.0501
    assert h.period() is None and h.reasons == {'command_timeout'}      # after 2 periods, not 50
    assert h.core.brake.reasons['command_timeout'].value == pytest.approx(0.0501)


def test_a_brake_episode_records_the_periods_since_each_peers_last_message():
    """What a dead peer cost the limb in plant periods (the kill benchmark's figure), beside the wall times."""
    h = Harness(command_timeout=0.05, heartbeat_timeout=0.0).start()
    for k in range(5):                             # answered periods 0..4, the heartbeat stops after period 2
        h.period()
        h.command()
        if k < 3:
            h.core.heartbeat(0.5)
    h.now = 0.01
    for _ in range(3):                             # the controller falls silent: periods 5, 6, 7 unanswered
        assert h.period() is not None
    h.now = 0.0701
    assert h.period() is None                      # period 8: the timeout latches and the drums lock
    episode = h.core.brake_episodes[-1]
    assert episode['reason'] == 'command_timeout' and episode['latch_step'] == episode['applied_step'] == 8
    assert episode['last_command_step'] == 5 and episode['last_heartbeat_step'] == 3
    assert h.core.report()['brake_episodes'][-1] == episode


def test_wall_command_timeout_counts_from_the_first_unanswered_sample_and_credits_own_stalls():
    h = Harness(command_timeout=0.05, heartbeat_timeout=0.0).start()
    h.now = 1.0                                    # no sample went out for 1 s: nothing was owed
    assert h.period() is not None                  # the first sample since the command: owed from now
    h.now = 1.04
    h.core.own_stall(0.03)                         # the driver itself did not run for 30 ms of it
    h.now = 1.07
    assert h.period() is not None
    h.now = 1.0801
    assert h.period() is None and h.reasons == {'command_timeout'}
    h = Harness(command_timeout=0.05, heartbeat_timeout=0.0).start()
    for _ in range(3):                             # answered samples keep it quiet whatever the gaps
        h.period()
        h.now += 0.04
        h.command()
    assert not h.core.brake.stopped
    assert h.core.stats.values('command_gap_ms').tolist() == pytest.approx([40.0] * 3)
    assert h.core.stats.values('command_response_ms').tolist() == pytest.approx([40.0] * 3)
    assert h.core.stats.values('command_gap_periods').tolist() == [1, 1, 1]


def test_wall_command_watchdog_is_fed_only_by_answers_to_unanswered_samples():
    """The command's stamp names the sample it answers: a controller that repeats an old answer (its
    sensor input frozen, its timer still publishing) is silent to the watchdog, and brakes it."""
    h = Harness(command_timeout=0.05, heartbeat_timeout=0.0).start()
    h.period()                                     # stamped 0 (the harness's wall clock starts there)
    h.period()                                     # sample A out at t = 0
    answered = h.core.sample_stamp_ns
    assert h.command(stamp_ns=answered) is None
    h.now = 0.001
    h.period()                                     # sample B out at t = 1 ms: owed from now
    for k in range(49):                            # the same answer to A, every ms: accepted, not late
        h.now = 0.002 + k * 0.001
        assert h.command(stamp_ns=answered) is None
        assert h.period() is not None
    h.now = 0.0511
    assert h.period() is None and h.reasons == {'command_timeout'}
    assert h.core.brake.reasons['command_timeout'].value == pytest.approx(0.0501)
    assert counts(h.core) == {}


def test_wall_command_answering_one_sample_leaves_the_next_one_owed_from_its_own_send_time():
    h = Harness(command_timeout=0.05, heartbeat_timeout=0.0).start()
    h.period()                                     # stamped 0 (the harness's wall clock starts there)
    h.period()                                     # sample A at t = 0
    a = h.core.sample_stamp_ns
    h.now = 0.03
    h.period()                                     # sample B at t = 30 ms
    h.now = 0.04
    assert h.command(stamp_ns=a) is None           # A answered after 40 ms: B is still owed, since 30 ms
    assert h.core.command_watchdog.age() == pytest.approx(0.01)
    h.now = 0.0801
    assert h.period() is None and h.reasons == {'command_timeout'}


def test_wall_command_watchdog_brakes_a_controller_falling_behind_by_the_timeout():
    """A controller answering in order at half the sample rate (a starved one working off its queue) falls
    behind by 0.5 ms per ms: each answer is to a newer sample, but the oldest unanswered one's wait reaches
    the timeout after ~100 ms, and the drums brake instead of running on ever staler commands."""
    h = Harness(command_timeout=0.05, heartbeat_timeout=0.0).start()
    h.period()                                     # stamped 0 (the harness's wall clock starts there)
    stamps, braked_at = [], None
    for k in range(200):
        if h.period() is None:
            braked_at = k
            break
        stamps.append(h.core.sample_stamp_ns)
        h.now += 0.001
        if k % 2:
            assert h.command(stamp_ns=stamps[k // 2]) is None
    assert h.reasons == {'command_timeout'} and counts(h.core) == {}
    assert braked_at == pytest.approx(100, abs=3)


def test_wall_command_watchdog_beyond_its_pending_memory_errs_towards_an_early_stop(monkeypatch):
    """More unanswered samples than it remembers one by one (a timeout above 1 s at 1 kHz): the last
    entry stands for the rest with its earlier send time, so the age is never short."""
    from cdlr_driver.core import ResponseWatchdog
    monkeypatch.setattr(ResponseWatchdog, 'MAX_PENDING', 4)
    h = Harness(command_timeout=5.0, heartbeat_timeout=0.0).start()
    h.period()                                     # stamped 0 (the harness's wall clock starts there)
    stamps = []
    for _ in range(10):                            # samples at 0..9 ms, none answered
        h.period()
        stamps.append(h.core.sample_stamp_ns)
        h.now += 0.001
    assert h.command(stamp_ns=stamps[3]) is None   # answers the 4th: the 5th (sent at 4 ms) is owed
    assert h.core.command_watchdog.age() >= h.now - 0.004 - 1e-12
    assert h.command(stamp_ns=stamps[9]) is None and h.core.command_watchdog.age() == 0.0


@pytest.mark.parametrize('stamp_ns', [0, None])
def test_wall_command_without_a_stamp_answers_every_sample(stamp_ns):
    """A hand-made publisher leaves the stamp 0; /cdlr/torque_command has none: the newest sample counts."""
    h = Harness(command_timeout=0.05, heartbeat_timeout=0.0).start()
    for _ in range(100):
        h.period()
        h.now += 0.001
        if stamp_ns is None:
            assert h.core.torque_command(GOOD) is None
        else:
            assert h.core.motor_command(NAMES, GOOD, (), stamp_ns) is None
    assert not h.core.brake.stopped and counts(h.core) == {}


def test_heartbeat_timeout_on_the_injected_clock():
    h = Harness(heartbeat_timeout=0.1).start()
    h.core.sample_published()                          # at t = 0: the supervisor owes its heartbeat
    h.now = 0.1
    h.command()
    assert h.period() is not None                      # exactly the timeout is still fresh
    h.core.sample_published()                          # later samples do not restart the count
    h.now = 0.1005
    h.command()
    assert h.period() is None
    assert h.reasons == {'heartbeat_timeout'}
    assert h.core.brake.reasons['heartbeat_timeout'].value == pytest.approx(0.1005)
    # a dead supervisor keeps the brake: the reset refuses while samples go unanswered
    h.now = 5.0
    h.command()
    assert h.core.reset()[0] is False


def test_heartbeat_silence_counts_from_the_first_unanswered_sample_not_from_a_stall_of_the_driver():
    """The driver itself stalled 1 s (no sample went out, nothing to answer): no heartbeat_timeout."""
    h = Harness(heartbeat_timeout=0.1).start()
    for k in range(5):                                 # answered samples, 1 ms apart
        h.now = k * 1e-3
        h.core.sample_published()
        h.core.heartbeat(0.5)
        h.command()
        assert h.period() is not None
    # the sample of the last period went out; the machine stalled (driver and supervisor) for ~1 s
    h.now = 1.0
    h.core.own_stall(0.995)                            # the shell's loop woke this late
    h.command()
    assert h.period() is not None and not h.core.brake.engaged
    h.now = 1.002
    h.core.heartbeat(0.5)                              # the supervisor answers once it runs again
    assert h.period() is not None and not h.core.brake.engaged
    stats = h.core.stats.report()
    assert stats['heartbeat_gap_ms']['max'] == pytest.approx(998.0)         # the gap the old watchdog judged
    assert stats['heartbeat_response_ms']['max'] < 10.0                     # what this one judges


def test_a_dead_supervisor_is_still_a_stop_despite_stalls_of_the_driver():
    h = Harness(heartbeat_timeout=0.1).start()
    h.period()                                         # a sample at t = 0, never answered
    for k in range(1, 20):
        h.now = k * 0.02
        h.core.own_stall(0.005)                        # 5 ms of every 20 ms stalled: 15 ms charged
        h.command()
        h.period()
    assert h.reasons == {'heartbeat_timeout'}
    assert h.core.brake.reasons['heartbeat_timeout'].value == pytest.approx(0.105)   # 0.14 s - 7 x 5 ms


def test_heartbeat_timeout_is_the_lockstep_gates_to_judge_in_lockstep():
    h = Harness(sim_clock=True, lockstep=True, heartbeat_timeout=0.1).start()
    h.now = 100.0                                      # wall time runs on while the simulation waits
    h.command()
    assert h.period() is not None and not h.core.brake.engaged


def test_disabled_heartbeat_watchdog_never_brakes():
    h = Harness(heartbeat_timeout=0.0).start()
    h.now = 1e6
    h.command()
    assert h.period() is not None


@pytest.mark.parametrize('index', [math.nan, 0.0099, 0.0, -1.0, -math.inf])
def test_unsafe_or_nan_heartbeat_brakes_with_index_below_threshold(index):
    h = Harness().start()
    h.core.heartbeat(index)
    assert h.reasons == {'index_below_threshold'} and h.period() is None
    value = h.core.brake.reasons['index_below_threshold'].value
    assert (math.isnan(value) and math.isnan(index)) or value == index


@pytest.mark.parametrize('threshold,index,brakes', [(0.01, 0.01, False), (0.01, 1.0, False), (0.0, math.nan, False),
                                                    (-1.0, 0.0, False), (0.5, 0.4, True)])
def test_index_threshold(threshold, index, brakes):
    h = Harness(brake_on_index_below=threshold).start()
    h.core.heartbeat(index)
    assert ('index_below_threshold' in h.reasons) == brakes


def test_the_index_rule_arms_once_the_published_tensions_are_up():
    h = Harness(index_arm_tension=12.0, index_arm_dwell=0.1).start()
    hanging = [5.0, 5.5, 3.1, 5.2]
    for k in range(50):                                   # the hanging start: S_index below S*, no brake
        h.core.tensions_published(k * 1e-3, hanging)
        h.core.heartbeat(0.004)
    assert not h.reasons and h.period() is not None
    t = 0.05
    while h.core.index_arming.decision.state == 'pretensioning':
        t += 1e-3
        h.core.tensions_published(t, [15.0] * 4)
        h.core.heartbeat(0.02)
        assert not h.reasons and t < 0.5
    h.core.heartbeat(0.004)                               # armed: the rule applies
    assert h.reasons == {'index_below_threshold'}


def test_a_start_that_never_pretensions_arms_the_index_rule_at_its_timeout():
    h = Harness(index_arm_tension=12.0, index_arm_dwell=0.1, index_arm_timeout=0.2).start()
    for k in range(201):
        h.core.tensions_published(k * 1e-3, [5.0] * 4)
        h.core.heartbeat(0.004)
    assert h.core.index_arming.decision.state == 'failed' and h.reasons == {'index_below_threshold'}


def test_estop_engages_and_its_clearing_clears_only_the_estop_reason():
    h = Harness().start()
    h.core.estop(True)
    assert h.reasons == {'estop'} and h.period() is None
    h.core.estop(False)
    assert h.reasons == set() and h.period() is not None
    assert h.brake_messages == [True, False]
    h.core.estop(True)
    h.core.heartbeat(math.nan)
    h.core.estop(False)
    assert h.reasons == {'index_below_threshold'} and h.period() is None


def test_estop_is_not_cleared_by_the_driver_reset():
    h = Harness().start()
    h.core.estop(True)
    ok, message = h.core.reset()
    assert ok and message == 'driver watchdog latches cleared; still braked by the supervisor e-stop'
    assert h.reasons == {'estop'}


# ---- exclusive inputs ----------------------------------------------------------
@pytest.mark.parametrize('who,reason,text', [
    ('commanders', 'multiple_commanders', 'multiple commanders (2 publishers)'),
    ('heartbeat_publishers', 'multiple_heartbeat_publishers', 'multiple heartbeat publishers (2 publishers)'),
])
def test_second_publisher_brakes_and_reset_is_refused_while_it_lasts(who, reason, text):
    h = Harness(exclusive_check_periods=5).start()
    for _ in range(5):                       # steps 0..4; step 0 was checked with one publisher each
        assert h.period() is not None
    h.command()
    h.core.heartbeat(0.5)
    setattr(h, who, 2)
    for _ in range(4):                       # steps 5..8: only step 5 is a check
        h.period()
    assert h.reasons == {reason}
    assert h.core.brake.reasons[reason].value == 2 and h.core.brake.reasons[reason].time == pytest.approx(5e-3)
    h.command()
    h.core.heartbeat(0.5)
    ok, message = h.core.reset()
    assert not ok and message == f'driver brake kept: {text}'
    assert h.reasons == {reason}
    setattr(h, who, 1)
    ok, message = h.core.reset()
    assert ok and message == f'driver watchdog latches cleared: {reason}'
    assert h.period() is not None


def test_publishers_are_checked_only_every_exclusive_check_periods():
    h = Harness(exclusive_check_periods=5).start()
    h.period()                               # step 0 checked
    h.commanders = 3
    for _ in range(4):
        h.command()
        assert h.period() is not None        # steps 1..4 not checked
    h.command()
    assert h.period() is None and h.core.brake.reasons['multiple_commanders'].value == 3


def test_a_second_commander_is_named_in_the_log_diagnostics_and_report(caplog):
    h = Harness(exclusive_check_periods=5).start()
    h.commanders = 2
    with caplog.at_level(logging.ERROR, logger='test_driver_core'):
        for _ in range(11):                  # checks at steps 0, 5, 10: the names are asked once, at the latch
            h.command()
            h.period()
    assert h.reasons == {'multiple_commanders'} and h.name_queries == 1
    named = '/cdlr/motor_command: /cdlr_fsmva (gid 01.0f); /cdlr/motor_command: /intruder_1 (gid 02.01)'
    assert f'multiple_commanders: publishers {named}' in caplog.text
    assert h.core.diagnostics().values['multiple_commanders_publishers'] == named
    assert h.core.report()['shared_input_publishers'] == {'multiple_commanders': named.split('; ')}


def test_a_commander_whose_name_is_not_discovered_yet_is_named_at_a_later_check():
    h = Harness(exclusive_check_periods=5).start()
    h.commanders = 2
    answers = [['/cdlr/motor_command: /_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_ (gid 02.01)'],
               ['/cdlr/motor_command: /intruder (gid 02.01)']]
    h.named = lambda reason: answers[min(h.core.step_index // 5, 1)]
    h.core.name_publishers = h.named
    for _ in range(16):
        h.command()
        h.period()
    assert h.core.shared_input_publishers == {'multiple_commanders': answers[1]}


def test_exclusive_inputs_off_neither_brakes_nor_refuses_reset():
    h = Harness(exclusive_inputs=False).start()
    h.commanders = h.heartbeat_publishers = 4
    for _ in range(10):
        h.command()
        assert h.period() is not None
    assert h.core.reset() == (True, 'driver watchdog latches cleared')


# ---- reset -------------------------------------------------------------------
def test_reset_refused_before_any_input_with_every_reason():
    h = Harness()
    assert h.core.reset() == (False, 'driver brake kept: no valid motor command within the command timeout; '
                                     'no safety heartbeat within the heartbeat timeout; S_index nan below 0.01')


def test_reset_refused_with_the_documented_reasons_and_accepted_once_fresh():
    h = Harness(command_timeout=0.003, heartbeat_timeout=0.1).start()
    for _ in range(5):
        h.period()
    h.now = 0.5
    h.period()
    assert h.reasons == {'command_timeout', 'heartbeat_timeout'}
    assert h.core.reset() == (False, 'driver brake kept: no valid motor command within the command timeout; '
                                     'no safety heartbeat within the heartbeat timeout')
    h.command()
    assert h.core.reset() == (False, 'driver brake kept: no safety heartbeat within the heartbeat timeout')
    h.core.heartbeat(0.005)
    assert h.core.reset() == (False, 'driver brake kept: S_index 0.005 below 0.01')
    h.core.heartbeat(0.02)
    ok, message = h.core.reset()
    assert ok and message == ('driver watchdog latches cleared: '
                              'command_timeout, heartbeat_timeout, index_below_threshold')
    assert h.reasons == set() and h.brake_messages[-1] is False
    assert h.period() is not None


def test_reset_accepts_inputs_exactly_at_their_timeouts():
    h = Harness(command_timeout=0.1, heartbeat_timeout=0.1).start()
    h.core.estop(True)
    for _ in range(2):
        h.period()
    h.now = 0.1
    assert h.core.reset()[0]
    h.period()
    h.now = 0.1001
    assert h.core.reset() == (False, 'driver brake kept: no valid motor command within the command timeout; '
                                     'no safety heartbeat within the heartbeat timeout')


def test_reset_without_heartbeat_watchdog_does_not_ask_for_a_heartbeat():
    h = Harness(heartbeat_timeout=0.0, brake_on_index_below=0.0)
    h.command()
    assert h.core.reset() == (True, 'driver watchdog latches cleared')



# ---- lockstep gate -------------------------------------------------------------
def lockstep(**overrides):
    h = Harness(sim_clock=True, lockstep=True, lockstep_wait_timeout=0.5, **overrides)
    h.core.sample_published()
    return h


def lockstep_period(h):
    h.core.begin_period()
    h.core.end_period()
    h.core.sample_published()


def test_lockstep_waits_for_the_command_and_heartbeat_of_the_current_sample():
    h = lockstep()
    h.core.begin_lockstep_wait()
    assert not h.core.lockstep_may_advance() and h.core.lockstep_missing() == ['command', 'heartbeat']
    h.command(stamp_ns=h.core.sample_stamp_ns)
    assert not h.core.lockstep_may_advance() and h.core.lockstep_missing() == ['heartbeat']
    h.core.heartbeat(0.5)
    assert h.core.lockstep_may_advance()
    lockstep_period(h)                       # sample 1: the inputs of sample 0 do not count
    h.core.begin_lockstep_wait()
    assert h.core.lockstep_missing() == ['command', 'heartbeat']
    h.command(stamp_ns=h.core.sample_stamp_ns - PERIOD_NS)      # the previous sample's again: not this one's
    h.core.heartbeat(0.5)
    assert h.core.lockstep_missing() == ['command']
    h.command(stamp_ns=h.core.sample_stamp_ns)
    assert h.core.lockstep_may_advance() and not h.core.brake.engaged


def test_lockstep_without_heartbeat_watchdog_waits_for_the_command_only():
    h = lockstep(heartbeat_timeout=0.0)
    h.core.begin_lockstep_wait()
    assert h.core.lockstep_missing() == ['command']
    h.core.torque_command(GOOD)              # no stamp: counts for the current sample
    assert h.core.lockstep_may_advance()


@pytest.mark.parametrize('deliver,silent', [('heartbeat', 'command'), ('command', 'heartbeat'), ('', None)])
def test_lockstep_wait_times_out_to_a_brake(deliver, silent):
    h = lockstep()
    h.core.begin_lockstep_wait()
    if deliver == 'heartbeat':
        h.core.heartbeat(0.5)
    elif deliver == 'command':
        h.command()
    h.now = 0.5
    assert not h.core.lockstep_may_advance()          # the deadline itself still waits
    h.now = 0.5001
    assert h.core.lockstep_may_advance()
    expected = {silent} if silent else {'command', 'heartbeat'}
    assert h.core.silent_peers == expected
    assert {r for r in h.reasons if not r.startswith('awaiting_')} == {f'{p}_timeout' for p in expected}
    assert all(h.core.brake.reasons[f'{p}_timeout'].value == 0.5 for p in expected)
    assert h.core.stats.counters['lockstep_wait_timeouts'] == 1


def test_lockstep_does_not_wait_again_for_a_peer_proven_silent_while_braked():
    h = lockstep().start()
    h.core.begin_lockstep_wait()
    assert h.core.lockstep_may_advance()
    lockstep_period(h)
    # the controller dies: one timeout, then the braked plant steps without waiting for it
    h.core.begin_lockstep_wait()
    h.core.heartbeat(0.5)
    h.now += 0.6
    assert h.core.lockstep_may_advance() and h.core.silent_peers == {'command'}
    for _ in range(3):
        lockstep_period(h)
        h.core.begin_lockstep_wait()
        assert not h.core.lockstep_may_advance()      # the heartbeat is still waited for
        h.core.heartbeat(0.5)
        assert h.core.lockstep_may_advance()          # the command is not
    assert h.core.stats.counters['lockstep_wait_timeouts'] == 1
    # released by a reset, the gate waits for every peer again
    h.command(stamp_ns=h.core.sample_stamp_ns)
    assert h.core.reset()[0]
    lockstep_period(h)
    h.core.begin_lockstep_wait()
    h.core.heartbeat(0.5)
    assert not h.core.lockstep_may_advance() and h.core.silent_peers == set()


def test_lockstep_timeout_before_the_first_command_is_a_stop():
    h = lockstep()
    h.core.begin_lockstep_wait()
    h.core.heartbeat(0.5)
    h.now = 1.0
    assert h.core.lockstep_may_advance()              # times out: a brake, a stop
    assert h.core.brake.stopped and h.core.silent_peers == {'command'}


def test_peers_connected_needs_readers_a_commander_and_a_heartbeat_publisher():
    h = Harness(min_sensor_subscribers=2, min_truth_subscribers=1)
    assert h.core.peers_connected(2, 2, 1)
    assert not h.core.peers_connected(1, 2, 1) and not h.core.peers_connected(2, 1, 1)
    assert not h.core.peers_connected(2, 2, 0)
    h.commanders = 0
    assert not h.core.peers_connected(2, 2, 1)
    h.commanders, h.heartbeat_publishers = 1, 0
    assert not h.core.peers_connected(2, 2, 1)
    assert Harness(heartbeat_timeout=0.0, min_sensor_subscribers=0).core.peers_connected(0, 0, 0)


# ---- the invalid-command property ------------------------------------------------
FINITE = st.floats(-1e3, 1e3, allow_nan=False)
NONFINITE = st.sampled_from([math.nan, math.inf, -math.inf])
HUGE = st.floats(60.0, 1e300, exclude_min=True).flatmap(lambda v: st.sampled_from([v, -v]))
FAST = st.floats(200.0, 1e300, exclude_min=True)


def _with(values, i, v):
    values = list(values)
    values[i % len(values)] = v
    return values


def invalid_motor_command():
    ok4 = st.lists(st.floats(-30.0, 30.0), min_size=4, max_size=4)
    return st.one_of(
        st.tuples(st.just('names'), st.lists(st.sampled_from(NAMES + ('motor_5', '')), max_size=6)
                  .filter(lambda n: tuple(n) != NAMES), ok4, st.just([])),
        st.tuples(st.just('size'), st.just(NAMES), st.lists(FINITE, max_size=8).filter(lambda v: len(v) != 4),
                  st.just([])),
        st.tuples(st.just('size'), st.just(NAMES), ok4, st.lists(FINITE, min_size=1, max_size=8)
                  .filter(lambda v: len(v) != 4)),
        st.tuples(st.just('nonfinite'), st.just(NAMES), st.tuples(ok4, st.integers(0, 3), NONFINITE)
                  .map(lambda a: _with(*a)), st.just([])),
        st.tuples(st.just('nonfinite'), st.just(NAMES), ok4, st.tuples(ok4, st.integers(0, 3), NONFINITE)
                  .map(lambda a: _with(*a))),
        st.tuples(st.just('range'), st.just(NAMES), st.tuples(ok4, st.integers(0, 3), HUGE).map(lambda a: _with(*a)),
                  st.just([])),
        st.tuples(st.just('range'), st.just(NAMES), ok4, st.tuples(ok4, st.integers(0, 3), FAST)
                  .map(lambda a: _with(*a))),
    )


def invalid_torque_command():
    return st.one_of(st.lists(FINITE, max_size=8).filter(lambda v: len(v) != 4),
                     st.tuples(st.lists(FINITE, min_size=4, max_size=4), st.integers(0, 3),
                               st.one_of(NONFINITE, HUGE)).map(lambda a: _with(*a)))


EVENTS = st.lists(st.one_of(
    st.tuples(st.just('motor'), invalid_motor_command()),
    st.tuples(st.just('torque'), invalid_torque_command()),
    st.tuples(st.just('late'), st.integers(1, 10 ** 9)),     # a well-formed command for an older sample
    st.tuples(st.just('period'), st.none()),
), max_size=60)


def _apply(h, event):
    kind, arg = event
    if kind == 'motor':
        _, names, effort, velocity = arg
        assert h.core.motor_command(names, effort, velocity, h.core.sample_stamp_ns) is not None
    elif kind == 'torque':
        assert h.core.torque_command(arg) is not None
    elif kind == 'late':
        assert h.command(torque=[29.0] * 4, stamp_ns=h.core.cmd_stamp_ns - arg) == 'late_command'


@hyp_settings(max_examples=200, deadline=None)
@given(EVENTS)
def test_no_sequence_of_invalid_commands_changes_the_applied_command(events):
    """A twin core that never sees the invalid commands applies exactly the same, period by period."""
    h, twin = lockstep(), lockstep()
    for x in (h, twin):
        x.start()
        assert x.command(torque=[7.0, -7.0, 0.5, 20.0], velocity=[0.1, 0.2, 0.3, 0.4],
                         stamp_ns=x.core.sample_stamp_ns) is None
    for event in events:
        _apply(h, event)
        if event[0] == 'period':
            a, b = h.period(), twin.period()
            assert (a is None) == (b is None)
            if a is not None:
                assert np.array_equal(a.torque, b.torque) and np.array_equal(a.velocity, b.velocity)
    assert h.core.brake.snapshot() == twin.core.brake.snapshot()
    assert (h.core.cmd_stamp_ns, h.core.saturated_commands) == (twin.core.cmd_stamp_ns, 0)
    assert sum(h.core.rejected.values()) == sum(e[0] != 'period' for e in events)


@pytest.mark.parametrize('seed', [0, 1])
def test_invalid_commands_never_change_the_plants_applied_torque(seed):
    """The same property at the drive: a plant fed through a core with garbage between the periods
    applies bitwise the torques of a plant whose core never saw it."""
    from cdlr_driver.hardware import SimulatedHardware, start_robot
    from cdlr_model.config import default_config

    config = default_config()
    rng = np.random.default_rng(seed)
    runs = []
    for garbage in (True, False):
        h = Harness(heartbeat_timeout=0.0)
        hw = SimulatedHardware(start_robot(config, [0.25, 0.84, 0.37992], substep=2e-4, servo_velocity_gain=1.2))
        hold = hw.plant.holding_torque()
        h.command(torque=list(hold))
        applied = []
        for k in range(60):
            if garbage:
                for _ in range(rng.integers(0, 4)):
                    v = list(hold + rng.normal(0, 1, 4))
                    v[rng.integers(4)] = rng.choice([math.nan, math.inf, 1e9, -75.0])
                    h.core.torque_command(v) if rng.random() < 0.5 else h.command(torque=v)
            if k % 10 == 0:
                h.command(torque=list(hold + 0.01 * k), velocity=[0.0] * 4)
            hw.step(1e-3, h.core.begin_period(h.core.t_ns + PERIOD_NS), np.zeros(3))
            h.core.end_period()
            applied.append(hw.plant.applied_torque.copy())
        runs.append(np.array(applied))
        if garbage:
            assert sum(h.core.rejected.values()) > 0
    assert np.array_equal(runs[0], runs[1])


# ---- reporting -----------------------------------------------------------------
def test_diagnostics_values_in_their_published_order():
    h = Harness(sim_clock=True).start()
    h.command(torque=[math.nan] * 4)
    h.command(torque=[45.0, 0.0, 0.0, 0.0])
    h.period()
    h.period()
    h.core.heartbeat(0.0)
    d = h.core.diagnostics(['tracker_freeze'])
    assert d.braked and d.message.startswith('braked: index_below_threshold (value 0, t=0.0020 s)')
    assert list(d.values)[:6] == ['brake', 'brake_reasons', 'sim_time', 'steps', 'command_age_s',
                                  'last_s_index']
    assert d.values['brake'] == 'true' and d.values['sim_time'] == '0.002000' and d.values['steps'] == '2'
    assert d.values['command_age_s'] == '0.002000' and d.values['last_s_index'] == '0'
    assert [k for k in d.values if k.startswith('rejected_')] == [
        'rejected_command_nonfinite', 'rejected_command_size', 'rejected_command_names',
        'rejected_command_out_of_range', 'rejected_patient_force', 'rejected_late_command']
    assert d.values['rejected_command_nonfinite'] == '1' and d.values['saturated_commands'] == '1'
    assert d.values['faults_active'] == 'tracker_freeze'
    assert Harness().core.diagnostics().message == 'running'


def test_report_holds_the_run_outcome():
    h = Harness(sim_clock=True).start()
    h.period()
    h.core.estop(True)
    r = h.core.report()
    assert r['steps'] == 1 and r['sim_time'] == pytest.approx(1e-3)
    assert r['brake'] == {'estop': {'value': 1.0, 'time': pytest.approx(1e-3)}}
    assert r['rejected'] == {k: 0 for k in h.core.rejected} and r['saturated_commands'] == 0
    assert 'brake_wall_ns' in r['marks'] and 'counters' in r


def test_wall_clock_time_comes_from_the_shell_and_simulated_time_from_the_core():
    wall = Harness(sim_clock=False)
    wall.core.begin_period(now_ns=7_000_000)
    wall.core.end_period()
    assert wall.core.t_ns == 7_000_000 and wall.core.elapsed == pytest.approx(7e-3)
    sim = Harness(sim_clock=True)
    for _ in range(3):
        sim.core.begin_period()
        sim.core.end_period()
    assert sim.core.t_ns == 3 * PERIOD_NS


def test_settings_defaults_are_the_node_parameter_defaults():
    from cdlr_driver.driver_node import PARAMS
    defaults = {p.name: p.default for p in PARAMS}
    assert DriverSettings.from_params(defaults, NAMES, TAU_MAX, S_STAR) == \
        DriverSettings(NAMES, TAU_MAX, brake_on_index_below=S_STAR)
    sim = DriverSettings.from_params({**defaults, 'clock_mode': 'sim', 'control_rate': 500.0}, NAMES, TAU_MAX, S_STAR)
    assert sim.sim_clock and sim.lockstep and sim.period_ns == 2_000_000
    assert not DriverSettings.from_params({**defaults, 'lockstep': True}, NAMES, TAU_MAX, S_STAR).lockstep  # wall


def test_the_index_threshold_is_the_robot_configs_stop_threshold_unless_given():
    """S* has one source, the robot config (safety.estop_threshold): the unset parameter follows it;
    a given value (0 or below: off) is kept."""
    from cdlr_driver.driver_node import PARAMS
    defaults = {p.name: p.default for p in PARAMS}
    assert defaults['brake_on_index_below'] is None and S_STAR == 0.01
    assert DriverSettings.from_params(defaults, NAMES, TAU_MAX, 0.02).brake_on_index_below == 0.02
    for value in (0.05, 0.0, -1.0):
        s = DriverSettings.from_params({**defaults, 'brake_on_index_below': value}, NAMES, TAU_MAX, 0.02)
        assert s.brake_on_index_below == value and s.index_threshold_active == (value > 0)
    with pytest.raises(TypeError):
        DriverSettings(NAMES, TAU_MAX)          # no threshold of its own: the caller names S*


def test_motor_names_are_the_topic_contracts():
    import cdlr_common as rc
    assert NAMES == tuple(rc.MOTOR_NAMES)


def test_core_loop_and_hardware_import_no_ros():
    import subprocess
    import sys
    code = ('import sys, cdlr_driver.core, cdlr_driver.hardware, cdlr_driver.loop; '
            'bad = sorted(m for m in sys.modules if m.split(".")[0] in '
            '("rclpy", "rcl_interfaces", "std_msgs", "sensor_msgs", "cdlr_common")); '
            'print(bad); sys.exit(1 if bad else 0)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr


# ---- the hardware backend's faults (cdlr_canopen.backend.HardwareFault) -------------------------------------
def test_a_hardware_fault_latches_the_brake_with_its_reason_until_the_hardware_resets():
    from cdlr_canopen.backend import HardwareFault
    h = Harness().start()
    assert h.period() is not None
    fault = HardwareFault('heartbeat_lost', 3, 0x8130, 'node 3: no heartbeat for 61 ms', 0.0)
    h.core.hardware_faults([fault])
    h.core.hardware_faults([fault])                      # reported every period: latched once
    assert h.reasons == {'heartbeat_lost'} and h.core.brake.reasons['heartbeat_lost'].value == 3
    assert h.core.stop_reason() == 'heartbeat_lost' and h.period() is None
    h.command()
    h.core.heartbeat(0.5)
    assert h.core.reset(hardware_reset=lambda: (False, 'heartbeat_lost (node 3)')) == \
        (False, 'driver brake kept: hardware reset failed: heartbeat_lost (node 3)')
    assert h.reasons == {'heartbeat_lost'}
    ok, message = h.core.reset(hardware_reset=lambda: (True, ''))
    assert ok and message == 'driver watchdog latches cleared: heartbeat_lost' and h.reasons == set()
    h.core.hardware_faults([fault])                      # the same fault again after the reset: a new stop
    assert h.reasons == {'heartbeat_lost'}


def test_the_hardware_is_not_reset_while_the_drivers_own_inputs_are_unhealthy():
    calls = []
    h = Harness()
    ok, _ = h.core.reset(hardware_reset=lambda: calls.append(1) or (True, ''))
    assert not ok and calls == []
    assert h.core.stop_reason() == 'startup_hold'
