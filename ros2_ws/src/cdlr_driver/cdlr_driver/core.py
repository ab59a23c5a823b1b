"""The driver's safety policy, ROS-free: command validation, watchdogs, brake, reset, lockstep gate.

The driver node is a thin shell around DriverCore: it converts messages to
plain values, calls the core for every decision and publishes what comes
out (when it steps is loop.DriverLoop's). Topics are named by their constants
in cdlr_common.topics. Everything that decides whether a torque reaches the drums lives here,
so it is unit-tested in milliseconds instead of over DDS.

Clocks: the core's own time (`t_ns`, simulated or wall, set by the shell) stamps
brake reasons and, with a simulated clock, times the command watchdog;
`monotonic` (s) times the heartbeat watchdog, the wall-clock command watchdog
and the lockstep wait; `wall_ns` feeds the latency statistics. Tests inject
all three.
"""
from __future__ import annotations

import logging
import math
import time
from collections import deque
from dataclasses import dataclass, field, fields
from typing import Callable, NamedTuple, Sequence

import numpy as np

from cdlr_model.pretension_check import PRETENSIONING, PretensionStart, PretensionStartParams

from .brake import BrakeLatch
from .stats import LatencyStats

REJECT_REASONS = ('command_nonfinite', 'command_size', 'command_names', 'command_out_of_range', 'patient_force',
                  'late_command')
LOCKSTEP_PEERS = ('command', 'heartbeat')


@dataclass(frozen=True)
class DriverSettings:
    """The policy parameters; defaults are the node's parameter defaults (docs/parameters.md).

    brake_on_index_below has no default: the node's default is the robot config's stop threshold
    S* (safety.estop_threshold), which from_params takes from the loaded config.
    """
    motor_names: tuple[str, ...]            # the topic contract's joint names (cdlr_common.MOTOR_NAMES)
    motor_torque_limit: float               # N m; the drive saturates above it
    period_ns: int = 1_000_000              # control period
    sim_clock: bool = False                 # the core advances simulated time itself
    lockstep: bool = False                  # sim clock: a sample advances only when its inputs arrived
    command_reject_factor: float = 2.0
    command_velocity_max: float = 200.0
    command_timeout: float = 0.04           # s on the driver's clock (wall: monotonic; sim: simulated)
    heartbeat_timeout: float = 0.04         # s; 0 disables the heartbeat watchdog
    brake_on_index_below: float = field(kw_only=True)   # <= 0 disables
    # a start from hanging (a limb): the index rule waits until every published tension has stayed
    # >= index_arm_tension (N) for index_arm_dwell s, as the supervisor's arming does; 0 = from the start
    index_arm_tension: float = 0.0
    index_arm_dwell: float = 0.5
    index_arm_timeout: float = 6.0        # s; not pretensioned by then: the rule applies (and brakes)
    lockstep_wait_timeout: float = 0.5      # wall s
    exclusive_inputs: bool = True
    exclusive_check_periods: int = 5
    min_sensor_subscribers: int = 2
    min_truth_subscribers: int = 0

    @classmethod
    def from_params(cls, params: dict, motor_names: Sequence[str], motor_torque_limit: float,
                    estop_threshold: float) -> 'DriverSettings':
        """From the node's validated parameter values (same names); an unset brake_on_index_below is
        the robot config's estop_threshold."""
        sim = params['clock_mode'] == 'sim'
        given = {f.name: params[f.name] for f in fields(cls) if f.name in params and f.name != 'lockstep'}
        if given.get('brake_on_index_below') is None:
            given['brake_on_index_below'] = float(estop_threshold)
        return cls(motor_names=tuple(motor_names), motor_torque_limit=float(motor_torque_limit),
                   period_ns=int(round(1e9 / params['control_rate'])), sim_clock=sim,
                   lockstep=sim and params['lockstep'], **given)

    @property
    def period(self) -> float:
        return self.period_ns * 1e-9

    @property
    def heartbeat_watched(self) -> bool:
        return self.heartbeat_timeout > 0

    @property
    def index_threshold_active(self) -> bool:
        return self.brake_on_index_below > 0


UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'   # rmw's name of a node whose name is not discovered yet


class InputPublishers(NamedTuple):
    """How many nodes publish each exclusive input (counted by the shell from the ROS graph)."""
    commanders: int            # topics.MOTOR_COMMAND + topics.TORQUE_COMMAND together
    heartbeats: int            # topics.SAFETY_INDEX


class Actuation(NamedTuple):
    """What the drive applies for one period when the drums are not locked."""
    torque: np.ndarray                 # (4,) feed-forward torque, N m
    velocity: np.ndarray | None        # (4,) drum velocity reference, rad/s; None = torque mode


class DriverDiagnostics(NamedTuple):
    braked: bool
    message: str
    values: dict               # key -> string, in the published order


class InputWatchdog:
    """Silence detector of one peer's input stream.

    Armed by the peer's first valid message; until then the drums are held
    under `awaiting_reason` (a start-up hold, not a stop). Once armed, an
    input older than `timeout` (on `clock`'s scale) is a stop with
    `timeout_reason`. A defined start-up or a measured timeout only changes
    how `armed` and `timeout` are set, not the callers.
    """

    def __init__(self, awaiting_reason: str, timeout_reason: str, timeout: float, clock: Callable[[], float],
                 seconds_per_tick: float = 1.0, enabled: bool = True):
        self.awaiting_reason = awaiting_reason
        self.timeout_reason = timeout_reason
        self.timeout = timeout
        self.clock = clock
        self.seconds_per_tick = seconds_per_tick
        self.enabled = enabled
        self.armed = False
        self.last = clock()

    def feed(self, answered_ns: int | None = None) -> bool:
        """A valid input arrived; True if it is the first (the watchdog arms). `answered_ns`: see
        ResponseWatchdog."""
        first = not self.armed
        self.armed = True
        self.last = self.clock()
        return first

    def age(self) -> float:
        """Clock ticks since the last input (since construction before the first)."""
        return self.clock() - self.last

    def fresh(self) -> bool:
        return self.armed and self.age() <= self.timeout

    def expired(self) -> bool:
        return self.armed and not self.fresh()

    def sample_sent(self, stamp_ns: int | None = None) -> None:
        """This node published a sample (a peer watched since its last message owes nothing for it)."""

    def credit(self, stalled: float) -> None:
        """This process was not running for `stalled` ticks (nothing to credit since the last message)."""


class ResponseWatchdog(InputWatchdog):
    """Silence detector of a peer that answers this node's own samples (the controller's command,
    the supervisor's heartbeat).

    Its silence is counted from the first sample it has not answered, not from
    its last message: when this process stalls, no sample goes out and there
    is nothing to answer, so the stall is not taken for the peer's silence
    (in simulation the plant stands still with the driver; on a robot the
    driver's own stall is the drive's hardware watchdog's to catch). A dead
    peer is still a stop `timeout` after the first sample it left unanswered.

    An answer that names its sample (`feed(stamp)`: the motor command's stamp is
    the sensor sample it was computed from) clears the samples up to that one
    only: a peer that repeats an old answer, or answers stale samples, is silent
    to this watchdog. An answer without a stamp (the heartbeat, a torque command)
    clears every sample sent so far.
    """

    MAX_PENDING = 1024          # unanswered samples remembered one by one (1 s at 1 kHz)

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._pending: deque[list] = deque()    # [stamp or None, clock() when sent], oldest first

    @property
    def pending_since(self) -> float | None:
        """clock() of the first unanswered sample."""
        return self._pending[0][1] if self._pending else None

    def sample_sent(self, stamp_ns: int | None = None) -> None:
        pending = self._pending
        if not pending or (self.armed and len(pending) < self.MAX_PENDING):
            pending.append([stamp_ns, self.clock()])
        else:
            # unarmed (nothing is owed yet), or full (a timeout above 1 s): the newest entry stands for this
            # sample too, with its earlier send time, so the age errs towards an early stop, never a late one
            pending[-1][0] = stamp_ns

    def feed(self, answered_ns: int | None = None) -> bool:
        """An answer arrived (to the sample stamped `answered_ns`, or to every sample when None)."""
        first = super().feed()
        pending = self._pending
        if answered_ns is None or first:        # the first answer arms: nothing before it was owed
            pending.clear()
        else:
            while pending and (pending[0][0] is None or pending[0][0] <= answered_ns):
                pending.popleft()
        return first

    def age(self) -> float:
        """Ticks the oldest unanswered sample has waited (0 when every sample is answered)."""
        return 0.0 if not self._pending else self.clock() - self._pending[0][1]

    def gap(self) -> float:
        """Ticks since the peer's last message."""
        return self.clock() - self.last

    def credit(self, stalled: float) -> None:
        """This process was not running for `stalled` ticks: the peer is not charged with them."""
        if self._pending and stalled > 0:
            now = self.clock()
            for entry in self._pending:
                entry[1] = min(now, entry[1] + stalled)


class DriverCore:
    """All decisions of the simulated hardware driver, fed with plain values.

    Inputs (the shell calls these from its subscriptions): motor_command,
    torque_command, heartbeat, estop, patient_force, reset. Per control
    period: begin_period (watchdogs; what to apply) and end_period. Lockstep:
    sample_published, begin_lockstep_wait, lockstep_may_advance.
    """

    def __init__(self, settings: DriverSettings, holding_torque: Sequence[float], *, start_ns: int = 0,
                 input_publishers: Callable[[], InputPublishers] = lambda: InputPublishers(1, 1),
                 name_publishers: Callable[[str], list[str]] = lambda reason: [],
                 publish_brake: Callable[[bool], None] = lambda stopped: None,
                 logger=None, monotonic: Callable[[], float] = time.monotonic,
                 wall_ns: Callable[[], int] = time.time_ns):
        self.settings = s = settings
        self.input_publishers = input_publishers
        self.name_publishers = name_publishers    # reason -> the publishers of its topics, named (node, GID)
        self.shared_input_publishers: dict[str, list[str]] = {}   # reason -> who published, when it latched
        self.publish_brake = publish_brake
        self.logger = logger or logging.getLogger('cdlr_driver')
        self.monotonic = monotonic
        self.wall_ns = wall_ns
        self.brake = BrakeLatch()
        self.stats = LatencyStats()
        self.rejected = {reason: 0 for reason in REJECT_REASONS}
        self.saturated_commands = 0       # accepted, but above the motor limit (the drive saturates them)

        self.step_index = 0               # control periods applied
        self.t0_ns = self.t_ns = int(start_ns)
        self.cmd_torque = np.array(holding_torque, dtype=float)
        self.cmd_velocity: np.ndarray | None = None
        self.cmd_stamp_ns = -1            # sample stamp of the applied command (lockstep ordering)
        self.external_patient_force = np.zeros(3)
        self.heartbeats_received = 0
        self.last_index = math.nan
        self.command_watchdog = self._command_watchdog(s, monotonic)
        self._last_command_step = 0       # step_index of the last accepted command
        self._last_heartbeat_step = 0     # step_index of the last heartbeat
        self.heartbeat_watchdog = ResponseWatchdog('awaiting_first_heartbeat', 'heartbeat_timeout',
                                                   s.heartbeat_timeout, monotonic, enabled=s.heartbeat_watched)
        # the index rule's own arming on the tensions the driver publishes (the supervisor arms on the same
        # samples, so in lockstep both arm at the same one); a failed start arms it at once
        self.index_arming = None
        if s.index_arm_tension > 0:
            try:
                self.index_arming = PretensionStart(PretensionStartParams(
                    floor=s.index_arm_tension, margin=0.0, dwell=s.index_arm_dwell, timeout=s.index_arm_timeout,
                    t_max=1e9, slack=0.0))
            except ValueError as exc:
                raise ValueError(f"parameter 'index_arm_timeout' / 'index_arm_dwell': {exc}") from None
        # lockstep
        self.sample_stamp_ns = self.t_ns   # stamp of the last published sensor sample
        self.silent_peers: set[str] = set()
        self._lockstep_deadline = math.inf
        self._applying_command = False
        # each braking episode: when the stop latched and when the first period was applied braked (wall ns)
        self.brake_episodes: list[dict] = []
        self.run_ended = False            # the run is over (duration reached or stopped on request)
        self.hardware_faults_seen: set[tuple[str, int]] = set()   # (reason, node) latched since the last reset

    def _command_watchdog(self, s: DriverSettings, monotonic: Callable[[], float]) -> InputWatchdog:
        """The command watchdog on the driver's clock.

        Wall clock: monotonic seconds from the first sample the controller has not answered, a stall of
        this process not counted (as the heartbeat's): the driver's periods are no measure of time, its
        loop runs below 1 kHz. Simulated clock: simulated ns since the last command (the plant stands
        still with the driver; lockstep's lockstep_wait_timeout judges a silent controller first).
        """
        if s.sim_clock:
            return InputWatchdog('awaiting_first_command', 'command_timeout', int(round(s.command_timeout * 1e9)),
                                 lambda: self.t_ns, seconds_per_tick=1e-9)
        return ResponseWatchdog('awaiting_first_command', 'command_timeout', s.command_timeout, monotonic)

    # ---- time --------------------------------------------------------------
    @property
    def elapsed(self) -> float:
        """Seconds since start on the driver's clock (simulated or wall)."""
        return (self.t_ns - self.t0_ns) * 1e-9

    # ---- commands ----------------------------------------------------------
    def motor_command(self, names: Sequence[str], effort: Sequence[float], velocity: Sequence[float],
                      stamp_ns: int) -> str | None:
        """A topics.MOTOR_COMMAND sample; None if accepted, else the reject reason (counted)."""
        n = len(self.settings.motor_names)
        if list(names) != list(self.settings.motor_names):
            return self._reject('command_names')
        if len(effort) != n or len(velocity) not in (0, n):
            return self._reject('command_size')
        if not (_all_finite(effort) and _all_finite(velocity)):
            return self._reject('command_nonfinite')
        if not self._torque_in_range(effort) or any(abs(v) > self.settings.command_velocity_max for v in velocity):
            return self._reject('command_out_of_range')
        return self._accept(effort, velocity if len(velocity) else None, stamp_ns)

    def torque_command(self, torque: Sequence[float]) -> str | None:
        """A topics.TORQUE_COMMAND sample (no stamp); None if accepted, else the reject reason."""
        if len(torque) != len(self.settings.motor_names):
            return self._reject('command_size')
        if not _all_finite(torque):
            return self._reject('command_nonfinite')
        if not self._torque_in_range(torque):
            return self._reject('command_out_of_range')
        return self._accept(torque, None, None)

    def _reject(self, reason: str) -> str:
        self.rejected[reason] += 1
        return reason

    def _torque_in_range(self, torque) -> bool:
        # above the reject factor it is garbage; between 1x and it the drive saturates it
        return max(abs(v) for v in torque) <= self.settings.command_reject_factor * self.settings.motor_torque_limit

    def _accept(self, torque, velocity, stamp_ns: int | None) -> str | None:
        if stamp_ns is not None and stamp_ns <= 0 and not self.settings.sim_clock:
            stamp_ns = None         # a wall stamp is never 0: a command without one (a hand-made publisher)
        # a command for an older sample than the applied one: out of order, or a stale repeat
        if stamp_ns is not None and stamp_ns < self.cmd_stamp_ns:
            return self._reject('late_command')
        if max(abs(v) for v in torque) > self.settings.motor_torque_limit:
            self.saturated_commands += 1        # counted only once accepted: a rejected one never reaches the drive
        self.cmd_torque = np.array(torque, dtype=float)
        self.cmd_velocity = None if velocity is None else np.array(velocity, dtype=float)
        self.cmd_stamp_ns = stamp_ns if stamp_ns is not None else self.t_ns
        watchdog = self.command_watchdog
        if watchdog.armed:          # the measured gaps size the timeout (docs/realtime.md)
            self.stats.add('command_gap_periods', self.step_index - self._last_command_step)
            if isinstance(watchdog, ResponseWatchdog):
                self.stats.add('command_gap_ms', watchdog.gap() * 1e3)
                self.stats.add('command_response_ms', watchdog.age() * 1e3)
        self._last_command_step = self.step_index
        if watchdog.feed(stamp_ns):             # a wall-clock watchdog: the samples up to this one answered
            self._release_startup_hold(self.command_watchdog.awaiting_reason)
        if stamp_ns is not None and not self.settings.sim_clock:
            self.stats.add('sensor_to_command_ms', (self.wall_ns() - stamp_ns) * 1e-6)
        return None

    def patient_force(self, force: Sequence[float]) -> bool:
        """An external patient force (N); non-finite ones are rejected and counted."""
        if not _all_finite(force):
            self._reject('patient_force')
            return False
        self.external_patient_force = np.array(force, dtype=float)
        return True

    # ---- supervisor inputs -------------------------------------------------
    def heartbeat(self, index: float) -> None:
        """An S_index heartbeat; below the threshold (or NaN) it brakes at once."""
        self.heartbeats_received += 1
        self._last_heartbeat_step = self.step_index
        if self.heartbeat_watchdog.armed:      # the measured gaps size the timeout (docs/realtime.md)
            self.stats.add('heartbeat_gap_ms', self.heartbeat_watchdog.gap() * 1e3)
            self.stats.add('heartbeat_response_ms', self.heartbeat_watchdog.age() * 1e3)
        if self.heartbeat_watchdog.feed():
            self._release_startup_hold(self.heartbeat_watchdog.awaiting_reason)
        self.last_index = index
        if self._index_unsafe(index):
            self.engage('index_below_threshold', index)

    def _index_unsafe(self, index: float) -> bool:
        thr = self.settings.brake_on_index_below
        if self.index_arming is not None and self.index_arming.decision.state == PRETENSIONING:
            return False                            # the hanging start: the supervisor's start checks judge it
        return thr > 0 and not (index >= thr)      # NaN counts as unsafe

    def tensions_published(self, t: float, tensions) -> None:
        """The measured tensions of a published sample (sensor time t, s): the index rule's arming."""
        if self.index_arming is not None:
            self.index_arming.update(t, tensions)

    def estop(self, latched: bool) -> None:
        """The supervisor's latched e-stop; its clearing clears only the 'estop' reason."""
        if latched:
            self.engage('estop', 1.0)
        else:
            self.brake.clear('estop')
            self.publish_brake(self.brake.stopped)

    def reset(self, hardware_reset: Callable[[], tuple[bool, str]] | None = None) -> tuple[bool, str]:
        """The topics.DRIVER_RESET service: clear the driver's own latches if every input is healthy again
        and (hardware_reset, the backend's reset) the hardware's faults cleared.

        The supervisor's e-stop is not ours to clear: it goes with topics.ESTOP.
        """
        problems = []
        if not self.command_watchdog.fresh():
            problems.append('no valid motor command within the command timeout')
        if self.heartbeat_watchdog.enabled and not self.heartbeat_watchdog.fresh():
            problems.append('no safety heartbeat within the heartbeat timeout')
        if self._index_unsafe(self.last_index):
            problems.append(f'S_index {self.last_index:.4g} below {self.settings.brake_on_index_below}')
        if self.settings.exclusive_inputs:
            problems += [f'{reason.replace("_", " ")} ({n} publishers)' for reason, n in self.shared_inputs().items()]
        if not problems and hardware_reset is not None:
            ok, why = hardware_reset()
            if not ok:
                problems.append(f'hardware reset failed: {why}')
        if problems:
            return False, 'driver brake kept: ' + '; '.join(problems)
        self.hardware_faults_seen.clear()
        cleared = self.brake.clear_local()
        self.publish_brake(self.brake.stopped)
        message = ('driver watchdog latches cleared' + (f": {', '.join(cleared)}" if cleared else '')
                   + ('; still braked by the supervisor e-stop' if self.brake.engaged else ''))
        self.logger.warning(message)
        return True, message

    # ---- brake -------------------------------------------------------------
    def engage(self, reason: str, value: float) -> None:
        """Latch a stop reason (marks, logs and publishes the first stop)."""
        was_stopped = self.brake.stopped
        self.brake.engage(reason, value, self.elapsed)
        self.stats.mark(f'brake_{reason}_wall_ns', self.wall_ns())
        if not was_stopped:
            now = self.wall_ns()
            self.stats.mark('brake_wall_ns', now)
            if len(self.brake_episodes) < 10_000:
                # the periods too: the plant advances one per applied period, a stall of this process
                # moves the limb not at all (what a dead peer costs the limb: latch/applied_step minus
                # the step of its last message)
                self.brake_episodes.append({'reason': reason, 'latch_wall_ns': now, 'applied_wall_ns': None,
                                            'latch_step': self.step_index, 'applied_step': None,
                                            'last_command_step': self._last_command_step,
                                            'last_heartbeat_step': self._last_heartbeat_step})
            self.logger.error(f'BRAKE engaged: {reason} (value {value:.6g}) at t={self.elapsed:.4f} s')
            self.publish_brake(self.brake.stopped)

    def hardware_faults(self, faults) -> None:
        """The hardware backend's faults (cdlr_canopen.backend.HardwareFault: reason, node, code...): each new
        one latches the brake under its own reason (value: the node), until a reset."""
        for fault in faults:
            key = (fault.reason, fault.node)
            if key not in self.hardware_faults_seen:
                self.hardware_faults_seen.add(key)
                self.stats.counters[f'hardware_fault_{fault.reason}'] = fault.code
                self.logger.error(f'hardware fault {fault.reason} node {fault.node} code 0x{fault.code:04X}: '
                                  f'{fault.detail}')
                self.engage(fault.reason, fault.node)

    def stop_reason(self) -> str:
        """The first latched reason (for the hardware's own brake record), 'startup_hold' before any stop."""
        stops = sorted(k for k in self.brake.reasons if not k.startswith('awaiting_'))
        return stops[0] if stops else 'startup_hold'

    def _release_startup_hold(self, reason: str) -> None:
        if reason in self.brake.reasons:
            self.brake.clear(reason)
            self.publish_brake(self.brake.stopped)

    def own_stall(self, seconds: float) -> None:
        """The shell's loop woke `seconds` late (this process was not running, or its step overran).

        The supervisor and (wall clock) the controller, which answer our samples, are not charged
        with that time: when the whole machine stalls, their answers to the last sample before the
        stall are due only once it runs again (the supervisor skips one watchdog tick after its own
        stall, for the same reason).
        """
        self.stats.add('own_stall_ms', seconds * 1e3)
        self.heartbeat_watchdog.credit(seconds)
        self.command_watchdog.credit(seconds)

    # ---- exclusive inputs --------------------------------------------------
    def shared_inputs(self) -> dict[str, int]:
        """Exclusive inputs with more than one publisher: reason -> publisher count."""
        # DDS lets any node publish on a topic, and a KEEP_LAST queue is shared by all writers: a second
        # commander (or a flood) would mix with or crowd out the real one. One commander, one supervisor.
        counts = self.input_publishers()
        found = {'multiple_commanders': counts.commanders, 'multiple_heartbeat_publishers': counts.heartbeats}
        return {reason: n for reason, n in found.items() if n > 1}

    def _name_shared_input(self, reason: str) -> None:
        """Name every publisher of a shared exclusive input as the stop latches (a graph query: not per
        period; asked again at the next checks while a node's name has not been discovered yet, ROS's
        _NODE_NAME_UNKNOWN_): the intruder is the one that is not the graph's own node."""
        names = list(self.name_publishers(reason))
        if names and names != self.shared_input_publishers.get(reason):
            self.logger.error(f'{reason}: publishers {"; ".join(names)}')
        self.shared_input_publishers[reason] = names

    # ---- the control period ------------------------------------------------
    def begin_period(self, now_ns: int | None = None) -> Actuation | None:
        """Start a control period (wall clock: at `now_ns`): run the watchdogs.

        Returns the command to apply, or None: the drums are locked.
        """
        if now_ns is not None:
            self.t_ns = int(now_ns)
        self._run_watchdogs()
        self._applying_command = not self.brake.engaged
        if self.brake_episodes and self.brake_episodes[-1]['applied_wall_ns'] is None and self.brake.stopped:
            self.brake_episodes[-1].update(applied_wall_ns=self.wall_ns(), applied_step=self.step_index)
        return Actuation(self.cmd_torque, self.cmd_velocity) if self._applying_command else None

    def end_period(self) -> None:
        """The period has been applied: count it; a simulated clock advances one period."""
        if self._applying_command and self.cmd_stamp_ns >= 0 and not self.settings.sim_clock:
            self.stats.add('sensor_to_applied_ms', (self.wall_ns() - self.cmd_stamp_ns) * 1e-6)
        self.step_index += 1
        if self.settings.sim_clock:
            self.t_ns += self.settings.period_ns

    def _run_watchdogs(self) -> None:
        watchdogs = [w for w in (self.command_watchdog, self.heartbeat_watchdog) if w.enabled]
        # until each peer's first valid message the drums are simply held (not a fault)
        for w in watchdogs:
            if not w.armed:
                self.brake.engage(w.awaiting_reason, 0.0, self.elapsed)
        for w in watchdogs:
            # in lockstep the heartbeat's silence is the lockstep gate's to judge (wall time stands apart)
            if w is self.heartbeat_watchdog and self.settings.lockstep:
                continue
            if w.expired():
                self.engage(w.timeout_reason, w.age() * w.seconds_per_tick)
        if self.settings.exclusive_inputs and self.step_index % self.settings.exclusive_check_periods == 0:
            for reason, n in self.shared_inputs().items():
                if reason not in self.brake.reasons or UNKNOWN_NODE in ' '.join(
                        self.shared_input_publishers.get(reason, ())):
                    self._name_shared_input(reason)
                self.engage(reason, n)

    # ---- lockstep ----------------------------------------------------------
    def peers_connected(self, encoder_subscribers: int, tension_subscribers: int, truth_subscribers: int) -> bool:
        """Lockstep start: enough sensor readers, a commander and (if watched) a heartbeat publisher."""
        s = self.settings
        if not (encoder_subscribers >= s.min_sensor_subscribers and tension_subscribers >= s.min_sensor_subscribers
                and truth_subscribers >= s.min_truth_subscribers):
            return False
        counts = self.input_publishers()
        return counts.commanders >= 1 and (not s.heartbeat_watched or counts.heartbeats >= 1)

    def sample_published(self) -> None:
        """A sensor sample stamped `t_ns` went out: the supervisor owes it a heartbeat (lockstep waits
        for its command and heartbeat)."""
        self.sample_stamp_ns = self.t_ns
        self.heartbeat_watchdog.sample_sent()
        self.command_watchdog.sample_sent(self.t_ns)

    def lockstep_missing(self) -> list[str]:
        """Peers whose input for the current sample has not arrived (silent peers excluded)."""
        missing = []
        if self.cmd_stamp_ns < self.sample_stamp_ns and 'command' not in self.silent_peers:
            missing.append('command')
        if self.settings.heartbeat_watched and self.heartbeats_received <= self.step_index \
                and 'heartbeat' not in self.silent_peers:
            missing.append('heartbeat')
        return missing

    def begin_lockstep_wait(self) -> None:
        """Start waiting for the current sample's inputs (at most lockstep_wait_timeout wall s)."""
        self._lockstep_deadline = self.monotonic() + self.settings.lockstep_wait_timeout

    def lockstep_may_advance(self) -> bool:
        """Whether the plant may step past the current sample.

        True once the command and heartbeat of the sample arrived, or when the
        wait timed out: a silent peer in lockstep is a stop, not a slow-down,
        and while the drums stay locked it is not waited for again (its input
        is ignored under the brake anyway; the braked plant goes on being
        simulated).
        """
        if not self.brake.stopped:
            self.silent_peers.clear()
        missing = self.lockstep_missing()
        if not missing:
            return True
        if self.monotonic() <= self._lockstep_deadline:
            return False
        self.stats.counters['lockstep_wait_timeouts'] = self.stats.counters.get('lockstep_wait_timeouts', 0) + 1
        timeout = self.settings.lockstep_wait_timeout
        for peer in missing:
            self.engage(f'{peer}_timeout', timeout)
            self.silent_peers.add(peer)
        return True

    # ---- the end of the run ------------------------------------------------
    def end_run(self) -> None:
        """The run is over: no more samples go out (the shell announces it on topics.DRIVER_RUN_ENDED)."""
        if not self.run_ended:
            self.run_ended = True
            self.stats.mark('run_ended_wall_ns', self.wall_ns())
            self.logger.info(f'run ended at t={self.elapsed:.4f} s after {self.step_index} steps')

    def final_sample_missing(self) -> list[str]:
        """Peers that have not answered the last published sample yet (the end-of-run wait).

        A peer already judged silent (lockstep gate, or its watchdog's brake) and a peer never heard
        from are not waited for: their answer is not coming.
        """
        silent = self.silent_peers | {peer for peer in LOCKSTEP_PEERS if f'{peer}_timeout' in self.brake.reasons}
        missing = []
        if self.command_watchdog.armed and self.cmd_stamp_ns < self.sample_stamp_ns and 'command' not in silent:
            missing.append('command')
        hb = self.heartbeat_watchdog
        if hb.enabled and hb.armed and hb.pending_since is not None and 'heartbeat' not in silent:
            missing.append('heartbeat')
        return missing

    def begin_final_wait(self) -> None:
        """The run has ended: wait for the last sample's answers, at most lockstep_wait_timeout wall s."""
        self._lockstep_deadline = self.monotonic() + self.settings.lockstep_wait_timeout

    def final_wait_over(self) -> bool:
        """Whether the end-of-run wait is over: every answer arrived, or the wait timed out (counted
        and logged, not a stop: the plant no longer moves)."""
        missing = self.final_sample_missing()
        if not missing:
            return True
        if self.monotonic() <= self._lockstep_deadline:
            return False
        self.stats.counters['final_sample_unanswered'] = len(missing)
        self.logger.warning(f"run ended: no {' and no '.join(missing)} for the last sample within "
                            f'{self.settings.lockstep_wait_timeout:g} s')
        return True

    # ---- reporting ---------------------------------------------------------
    def diagnostics(self, faults_active: Sequence[str] = ()) -> DriverDiagnostics:
        braked = self.brake.engaged
        values = {
            'brake': str(braked).lower(),
            'brake_reasons': self.brake.describe(),
            'sim_time': f'{self.elapsed:.6f}',
            'steps': str(self.step_index),
            'command_age_s': f'{self.command_watchdog.age() * self.command_watchdog.seconds_per_tick:.6f}',
            'last_s_index': f'{self.last_index:.6g}',
            'run_ended': str(self.run_ended).lower(),
        }
        for reason, names in self.shared_input_publishers.items():
            values[f'{reason}_publishers'] = '; '.join(names)
        values.update({f'rejected_{k}': str(v) for k, v in self.rejected.items()})
        values['saturated_commands'] = str(self.saturated_commands)
        values['faults_active'] = ','.join(faults_active)
        values.update(self.stats.summary_strings())
        return DriverDiagnostics(braked, ('braked: ' + self.brake.describe()) if braked else 'running', values)

    def report(self) -> dict:
        """The stats file: timing, counters and marks, and the run's outcome."""
        report = self.stats.report()
        report.update({'steps': self.step_index, 'sim_time': self.elapsed, 'run_ended': self.run_ended,
                       'brake': self.brake.snapshot(),
                       'rejected': dict(self.rejected), 'saturated_commands': self.saturated_commands,
                       'brake_episodes': list(self.brake_episodes),
                       'shared_input_publishers': dict(self.shared_input_publishers)})
        return report


def _all_finite(values) -> bool:
    return all(math.isfinite(v) for v in values)
