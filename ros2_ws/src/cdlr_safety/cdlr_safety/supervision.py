"""The supervisor's rules, ROS-free: hard limits, the index rule, the limb rule, the stop latch, reset.

The supervisor node is a thin shell that feeds sensor samples in and
publishes what comes out; everything that decides a stop lives here so it can
be unit-tested fast.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from cdlr_model.config import RobotConfig
from cdlr_model.pretension_check import FAILED, READY, PretensionStart, PretensionStartParams

from .index import scalar_cable_directions, scalar_pulleys

# the rules that wait, on a start from hanging, until the cables are pretensioned (start_pretension)
ARMED_RULES = ('index_below_threshold', 'slack_cable', 'limb_overload', 'limb_length_mismatch')
LIMB_CONDITIONS = ('limb_overload', 'limb_length_mismatch')
_HIP_EPS = 1e-6             # m; a cuff closer than this to the hip has no limb direction

# the stop condition and detail of each silent stream (watchdog.StreamWatchdog's names)
SILENCE_CONDITIONS = {'encoders': ('stale_encoders', 'sensor stream silent'),
                      'tensions': ('stale_tensions', 'sensor stream silent'),
                      'controller': ('controller_silent', 'no motor command for the newest encoder samples')}


class SensorReadings:
    """What the supervisor knows from one encoder + load-cell sample: P, its speed, the tensions.

    The encoder kinematics and the load cells are those of the robot file: with a calibration
    section, its drum radii, reference lengths and pulleys (cdlr_model.kinematics) and its
    load-cell gain and offset (RobotConfig.measured_tensions); the nominal model without one.
    """

    def __init__(self, config: RobotConfig, initial_position):
        from cdlr_model.kinematics import EncoderPoseEstimator, Kinematics
        self.config = config
        # encoders read zero at the homing pose (cdlr_model.kinematics.default_home), as in the driver
        self.pose = EncoderPoseEstimator(Kinematics(config), np.asarray(initial_position, dtype=float))

    def convert(self, theta, omega, readings) -> tuple[np.ndarray, float, np.ndarray]:
        """(P, speed, tensions); P and speed NaN when the encoders are not finite or the kinematics fail."""
        from cdlr_model.kinematics import KinematicsError
        theta = np.array(theta, dtype=float)
        omega = np.array(omega, dtype=float)
        tensions = np.array(readings, dtype=float)
        if self.config.calibration is not None:
            tensions = self.config.measured_tensions(tensions)
        if np.all(np.isfinite(theta)) and np.all(np.isfinite(omega)):
            try:
                P, V = self.pose.update(theta, omega)
                return P, float(np.linalg.norm(V)), tensions
            except KinematicsError:
                pass
        return np.full(3, np.nan), math.nan, tensions


@dataclass(frozen=True)
class SupervisorLimits:
    """Hard limits checked besides the index (any one latches a stop)."""
    slack_threshold: float = 1.0          # N; below it a cable counts as slack
    tracker_disagreement: float = 0.003   # m; |P_tracker(t_meas) - P_encoders(t_meas)| (latency compensated)
    tracker_freeze_count: int = 20        # identical consecutive tracker samples = frozen tracker; 0 disables
    tracker_timeout: float = 0.25         # s without a tracker sample (sensor time)
    reset_min_safe_time: float = 1.0      # s the state must stay safe before a reset
    workspace_margin: float = 0.0         # m; shrinks the workspace box
    reset_hysteresis: float = 1.5         # a reset needs S_index >= this x S* (not just >= S*)
    # a start from hanging (a limb: the cables carry only the cuff until pretensioned): 0 = judge every
    # sample by every rule; > 0 = the index and slack rules apply once every measured tension has stayed
    # >= start_pretension (N, 50 ms low-pass) for start_dwell s, the start's own checks before that
    start_pretension: float = 0.0
    start_dwell: float = 0.5              # s
    start_timeout: float = 6.0            # s from the first sample (the controller's own start gives up at 5 s)
    # a limb hinged at a hip carries the cuff (LimbRule): 0 = no limb, the rule is off
    limb_length: float = 0.0              # m, hip centre to cuff
    limb_hip: tuple = (0.25, 0.84, 1.2)   # m, the hip joint centre (E1's)
    limb_max_compression: float = 80.0    # N, the cables' load along the limb on the joint (docs/safety.md)
    limb_length_tolerance: float = 0.025  # m, | |P - hip| - limb_length | at most this (docs/safety.md)
    limb_cuff_mass: float = 1.0           # kg, what the cables carry of their own (the cuff)

    def validate(self) -> None:
        for name in ('slack_threshold', 'tracker_disagreement', 'tracker_timeout', 'reset_min_safe_time',
                     'workspace_margin', 'reset_hysteresis', 'tracker_freeze_count', 'start_pretension',
                     'start_dwell', 'start_timeout', 'limb_length', 'limb_max_compression',
                     'limb_length_tolerance', 'limb_cuff_mass'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"parameter '{name}' = {v!r}: must be a finite number >= 0")
        hip = self.limb_hip
        if not (len(hip) == 3 and all(isinstance(v, (int, float)) and math.isfinite(v) for v in hip)):
            raise ValueError(f"parameter 'limb_hip' = {hip!r}: must be three finite numbers [x, y, z] (m)")
        if self.limb_length > 0:
            if not self.limb_max_compression > 0:
                raise ValueError(f"parameter 'limb_max_compression' = {self.limb_max_compression:g}: must be "
                                 'above 0 N with a limb (limb_length > 0)')
            if not 0 < self.limb_length_tolerance < self.limb_length:
                raise ValueError(f"parameter 'limb_length_tolerance' = {self.limb_length_tolerance:g}: must be "
                                 f'above 0 and below limb_length ({self.limb_length:g} m) with a limb')
        if self.start_pretension > 0:
            if not self.start_pretension > self.slack_threshold:
                raise ValueError(f"parameter 'start_pretension' = {self.start_pretension:g}: must be above "
                                 f"slack_threshold ({self.slack_threshold:g} N), or 0 (no start)")
            if not self.start_timeout > self.start_dwell:
                raise ValueError(f"parameter 'start_timeout' = {self.start_timeout:g}: must be longer than "
                                 f"start_dwell ({self.start_dwell:g} s)")

    def start_check(self, tension_max: float) -> PretensionStart | None:
        """The arming check of a start from hanging (cdlr_model.pretension_check), None without one."""
        if self.start_pretension <= 0:
            return None
        return PretensionStart(PretensionStartParams(
            floor=self.start_pretension, margin=0.0, dwell=self.start_dwell, timeout=self.start_timeout,
            t_max=max(float(tension_max), self.start_pretension * (1 + 1e-9)), slack=self.slack_threshold))


class LimbRule:
    """The load on a limb hinged at a hip, and the cuff's distance from the hip, from the sensors alone.

    The cuff P (encoder kinematics) sits at the end of a limb of length l on a hip H. With
    e = (H - P) / |H - P| (toward the hip, cdlr_model.limb_statics' convention) and u_i the unit
    vectors from P to the pulleys (index.scalar_cable_directions, the index's own), the limb's
    compression (the hip's reaction, > 0 pushes the cuff away from the hip) is

        N = e . sum_i T_i u_i - m_cuff g e_z

    the measured tensions' resultant along the limb minus the part of it that holds the cuff's
    weight (quasi-static: the cuff's inertia is left out; the cables' ringing that shakes it shows as
    the estimate's spread from sample to sample, docs/safety.md). The rule stops on
    N > max_compression (`limb_overload`, value N) and on | |H - P| - l | > tolerance
    (`limb_length_mismatch`, value |H - P|); a non-finite N (the cuff on the hip) counts as
    overload. Plain floats: a few microseconds a sample.
    """

    def __init__(self, config: RobotConfig, limits: SupervisorLimits):
        self.pulleys = scalar_pulleys(config)
        self.length = float(limits.limb_length)
        self.hip = tuple(float(v) for v in limits.limb_hip)
        self.max_compression = float(limits.limb_max_compression)
        self.tolerance = float(limits.limb_length_tolerance)
        self.cuff_weight = float(limits.limb_cuff_mass) * float(config.gravity)

    def measure(self, P, T) -> tuple[float, float]:
        """(N, |H - P|) at the cuff P (3 floats) under the tensions T (4 floats); N NaN on the hip."""
        x, y, z = P
        hx, hy, hz = self.hip
        vx, vy, vz = hx - x, hy - y, hz - z
        d = math.sqrt(vx * vx + vy * vy + vz * vz)
        if not d > _HIP_EPS:
            return math.nan, d
        ex, ey, ez = vx / d, vy / d, vz / d
        cables, _ = scalar_cable_directions(self.pulleys, x, y, z)
        c = 0.0
        for (ux, uy, uz, _), Ti in zip(cables, T):
            c += Ti * (ux * ex + uy * ey + uz * ez)
        return c - self.cuff_weight * ez, d

    def violations(self, compression: float, distance: float) -> list:
        out = []
        if not compression <= self.max_compression:
            out.append(('limb_overload', compression,
                        f'the cables load the limb with {compression:.1f} N (limb_max_compression '
                        f'{self.max_compression:g} N)'))
        if not abs(distance - self.length) <= self.tolerance:
            out.append(('limb_length_mismatch', distance,
                        f'|P - hip| = {distance:.4f} m, limb_length {self.length:g} +- {self.tolerance:g} m'))
        return out


@dataclass
class StopRecord:
    condition: str
    value: float
    time: float
    detail: str = ''

    def as_text(self) -> str:
        detail = f': {self.detail}' if self.detail else ''
        return f'{self.condition} (value {self.value:.6g} at t={self.time:.4f} s){detail}'


class MissedSamples:
    """Lockstep samples that never reached the rules, from their stamps.

    A lockstep driver stamps its samples on a fixed grid, one per control period, and the supervisor
    must evaluate every one; a sample lost on the way (a KEEP_LAST queue overwritten while the
    supervisor was starved, e.g. a bag played faster than it evaluates: DDS does not report those)
    leaves a hole in the grid. The grid step is the smallest stamp spacing seen, so the count is exact
    once two consecutive samples have arrived, whatever was lost before.
    """

    def __init__(self):
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self.step_ns: int | None = None
        self.evaluated = 0

    def add(self, stamp_ns: int) -> None:
        if self.last_ns is None:
            self.first_ns = self.last_ns = stamp_ns
        else:
            spacing = stamp_ns - self.last_ns
            if spacing > 0:
                if self.step_ns is None or spacing < self.step_ns:
                    self.step_ns = spacing
                self.last_ns = stamp_ns
        self.evaluated += 1

    @property
    def missed(self) -> int:
        """Grid points between the first and the last sample that were not evaluated."""
        if self.step_ns is None:
            return 0
        expected = round((self.last_ns - self.first_ns) / self.step_ns) + 1
        return max(0, expected - self.evaluated)


@dataclass
class Verdict:
    """What one sample says: the index, the factors and any violations."""
    index: float
    evaluation: object
    violations: list = field(default_factory=list)    # [(condition, value, detail)]

    @property
    def safe(self) -> bool:
        return not self.violations


class SafetySupervisor:
    """Latches a stop on S_index < S* or any hard-limit violation; resets only when safe long enough."""

    def __init__(self, config: RobotConfig, evaluator, limits: SupervisorLimits | None = None):
        self.config = config
        self.evaluator = evaluator
        self.limits = limits or SupervisorLimits()
        self.limits.validate()
        m = self.limits.workspace_margin
        self.box_lo = np.array([config.workspace_x[0], config.workspace_y[0], config.workspace_z[0]]) + m
        self.box_hi = np.array([config.workspace_x[1], config.workspace_y[1], config.workspace_z[1]]) - m
        self.stop: StopRecord | None = None
        self.safe_since: float | None = None
        self.last_verdict: Verdict | None = None
        self.last_time = 0.0
        self.stale_streams: set[str] = set()
        # encoder positions of the last ~0.2 s (sensor time), to compare the tracker at its own
        # measurement instant: its latency (5 ms) times the speed would otherwise eat the bound
        self._history: deque = deque(maxlen=256)
        self.tracker_identical = 0          # consecutive tracker samples equal to the previous one
        self._last_tracker = None
        self._tracker_nonfinite = 0         # non-finite tracker samples since the last evaluation
        self.tracker_gap = math.nan         # m, last |P_tracker - P_encoders| (margin to the bound)
        self.tracker_gap_max = 0.0          # m, largest since start
        self.run_ended = False              # the driver announced the end of its run (topics.DRIVER_RUN_ENDED)
        # a start from hanging: the arming check until every cable is pretensioned (limits.start_pretension)
        self.arming = self.limits.start_check(config.tension_max)
        self.armed_at: float | None = None if self.arming is not None else 0.0
        # a limb on a hip (limits.limb_length > 0): its load and the cuff's distance from the hip
        self.limb = LimbRule(config, self.limits) if self.limits.limb_length > 0 else None
        self.limb_compression = math.nan        # N, the last sample's estimate
        self.limb_length_error = math.nan       # m, the last sample's |P - hip| - limb_length
        self.limb_compression_max = -math.inf   # N, largest since armed
        self.limb_length_error_max = 0.0        # m, largest |error| since armed
        self.limb_counts = dict.fromkeys(LIMB_CONDITIONS, 0)    # samples judged in violation, by condition

    @property
    def arming_state(self) -> str:
        """'armed' (every rule applies), 'pretensioning' (the start's checks) or 'failed'."""
        if self.arming is None:
            return 'armed'
        return self.arming.decision.state

    def tracker_sample(self, t_meas: float, P) -> None:
        """Feed one optical-tracker sample (for freeze and non-finite detection)."""
        P = np.asarray(P, dtype=float)
        if not np.all(np.isfinite(P)):
            self._tracker_nonfinite += 1
            return
        if self._last_tracker is not None and np.array_equal(P, self._last_tracker):
            self.tracker_identical += 1
        else:
            self.tracker_identical = 0
        self._last_tracker = P

    def encoder_position_at(self, t: float):
        """Encoder-kinematics P at sensor time t (linear interpolation over the recent history)."""
        h = self._history
        if not h:
            return None
        if t >= h[-1][0]:
            return h[-1][1]
        if t <= h[0][0]:
            return h[0][1]
        for k in range(len(h) - 1, 0, -1):
            t0, P0 = h[k - 1]
            if t0 <= t:
                t1, P1 = h[k]
                a = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
                return P0 + a * (P1 - P0)
        return h[0][1]

    @property
    def latched(self) -> bool:
        return self.stop is not None

    def status(self, verdict: Verdict | None) -> str:
        """The one-line state for diagnostics: the latched stop first; after the driver's end of run,
        'run ended' (the normal end of a session, never an e-stop); else the verdict of the last sample."""
        if self.stop is not None:
            return 'E-STOP: ' + self.stop.as_text()
        if self.run_ended:
            return 'run ended'
        if verdict is None or verdict.safe:
            return 'safe'
        return 'unsafe: ' + ', '.join(c for c, _, _ in verdict.violations)

    def evaluate(self, t: float, P, speed: float, tensions, tracker_P=None, tracker_time=None) -> Verdict:
        """Check one synchronised sample (sensor time t); latch a stop on any violation."""
        P = np.asarray(P, dtype=float)
        T = np.asarray(tensions, dtype=float)
        violations = []
        if self.limb is not None:
            self.limb_compression = self.limb_length_error = math.nan
        if not (np.all(np.isfinite(P)) and np.all(np.isfinite(T)) and math.isfinite(speed)):
            ev = None
            index = 0.0
            violations.append(('non_finite_input', math.nan, 'NaN or infinite sensor value'))
        else:
            ev = self.evaluator.evaluate(P, T, speed)
            index = float(ev.index)
            t_max = float(T.max())
            if t_max > self.config.tension_max:
                violations.append(('over_tension', t_max, f'cable_{int(T.argmax()) + 1}'))
            t_min = float(T.min())
            if t_min < self.limits.slack_threshold:
                violations.append(('slack_cable', t_min, f'cable_{int(T.argmin()) + 1}'))
            if speed > self.config.v_max:
                violations.append(('over_speed', speed, ''))
            if np.any(P < self.box_lo) or np.any(P > self.box_hi):
                violations.append(('outside_workspace', float(np.max(np.maximum(self.box_lo - P, P - self.box_hi))),
                                   f'P = {np.round(P, 4).tolist()}'))
            if self.limb is not None:
                comp, dist = self.limb.measure(P.tolist(), T.tolist())
                self.limb_compression, self.limb_length_error = comp, dist - self.limb.length
                violations.extend(self.limb.violations(comp, dist))
            # the hard limits first: the stop record names the root cause (a slack cable also zeroes the index)
            if not index >= self.config.estop_threshold:
                reason = getattr(ev, 'reason', '') or ''
                violations.append(('index_below_threshold', index, str(reason)))
        if np.all(np.isfinite(P)):
            self._history.append((t, P.copy()))
        if self._tracker_nonfinite:
            violations.append(('non_finite_input', math.nan, 'NaN or infinite optical tracker value'))
            self._tracker_nonfinite = 0
        if tracker_P is not None and np.all(np.isfinite(P)):
            ref = P
            if tracker_time is not None:
                ref = self.encoder_position_at(tracker_time)
            gap = float(np.linalg.norm(np.asarray(tracker_P, dtype=float) - ref))
            self.tracker_gap = gap
            if gap > self.tracker_gap_max:
                self.tracker_gap_max = gap
            if not gap <= self.limits.tracker_disagreement:
                violations.append(('tracker_disagreement', gap, 'optical tracker vs encoder kinematics'))
        n_freeze = self.limits.tracker_freeze_count
        if n_freeze > 0 and self.tracker_identical >= n_freeze:
            violations.append(('tracker_freeze', float(self.tracker_identical),
                               'consecutive identical optical tracker samples'))
        if tracker_time is not None and self.limits.tracker_timeout > 0:
            age = t - tracker_time
            if age > self.limits.tracker_timeout:
                violations.append(('stale_optical_position', age, 'no tracker sample'))
        for stream in sorted(self.stale_streams):
            condition, detail = silence_condition(stream)
            violations.append((condition, math.nan, detail))
        if self.arming is not None:
            violations = self._start_rules(t, T, violations)
        if self.limb is not None and self.arming is None:
            self._limb_record(violations)
        verdict = Verdict(index=index if math.isfinite(index) else 0.0, evaluation=ev, violations=violations)
        self._latch(t, verdict)
        self.last_verdict = verdict
        self.last_time = t
        return verdict

    def _start_rules(self, t: float, T: np.ndarray, violations: list) -> list:
        """Before the robot is pretensioned: the index and slack rules give way to the start's checks."""
        d = self.arming.update(t, T)
        if d.state == READY:
            self.arming, self.armed_at = None, t          # armed: this sample is judged by every rule
            return violations
        kept = [v for v in violations if v[0] not in ARMED_RULES]
        if d.state == FAILED:
            kept.insert(0, (f'start_{d.reason}', d.lowest, d.detail))
        return kept

    def _limb_record(self, violations: list) -> None:
        """Armed: the limb rule's largest values and its counts of violating samples."""
        comp, err = self.limb_compression, self.limb_length_error
        if comp > self.limb_compression_max:          # NaN (a non-finite sample) compares False
            self.limb_compression_max = comp
        if abs(err) > self.limb_length_error_max:
            self.limb_length_error_max = abs(err)
        for v in violations:
            if v[0] in self.limb_counts:
                self.limb_counts[v[0]] += 1

    def report_stale(self, stream: str, age: float, t: float | None = None) -> None:
        """A sensor stream, or the controller's answers to it, went silent (checked by the node's
        wall-clock watchdog): a stop (stale_<stream>, controller_silent) until the stream is back."""
        self.stale_streams.add(stream)
        if self.stop is None:
            condition, detail = silence_condition(stream)
            self.stop = StopRecord(condition, age, self.last_time if t is None else t, detail)
        self.safe_since = None

    def report_fresh(self, stream: str) -> None:
        self.stale_streams.discard(stream)

    def _latch(self, t: float, verdict: Verdict) -> None:
        resettable = verdict.safe and verdict.index >= self.limits.reset_hysteresis * self.config.estop_threshold
        if resettable:
            if self.safe_since is None:
                self.safe_since = t
        else:
            self.safe_since = None
        if not verdict.safe:
            if self.stop is None:
                cond, value, detail = verdict.violations[0]
                self.stop = StopRecord(cond, value, t, detail)

    def request_reset(self) -> tuple[bool, str]:
        """Clear the latch only if the state is safe now and has been for the minimum time."""
        if self.stop is None:
            return True, 'no stop latched'
        v = self.last_verdict
        if v is None or not v.safe or self.stale_streams:
            now = ', '.join(c for c, _, _ in v.violations) if v is not None and v.violations else 'no sample'
            return False, f'refused: still unsafe ({now}); latched stop: {self.stop.as_text()}'
        need = self.limits.reset_hysteresis * self.config.estop_threshold
        if v.index < need:
            return False, (f'refused: S_index {v.index:.4g} is below the reset level {need:.4g} '
                           f'({self.limits.reset_hysteresis:g} x S*); latched stop: {self.stop.as_text()}')
        safe_for = self.last_time - self.safe_since if self.safe_since is not None else 0.0
        if safe_for < self.limits.reset_min_safe_time:
            return False, (f'refused: safe for {safe_for:.3f} s only, {self.limits.reset_min_safe_time:.3f} s '
                           f'required; latched stop: {self.stop.as_text()}')
        cleared = self.stop.as_text()
        self.stop = None
        return True, f'stop cleared ({cleared}); S_index {v.index:.4g}'


def silence_condition(stream: str) -> tuple[str, str]:
    """(stop condition, detail) of a silent stream."""
    return SILENCE_CONDITIONS.get(stream, (f'stale_{stream}', 'stream silent'))
