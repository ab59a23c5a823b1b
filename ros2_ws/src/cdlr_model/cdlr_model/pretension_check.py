"""The start of a session on a limb: the check that the cables are pretensioned before motion (ROS-free).

A cuff on a limb hangs on the cables at about the cuff's weight (5.3 N per cable
on E1's start pose); the controller's limb distribution wants every cable at
limb_floor (25 N). Motion is allowed only once every *measured* tension has
stayed above floor - margin for a dwell time. The checks of its own:

- ``timeout``: not pretensioned within `timeout` s of the first sample: brake,
  naming the lowest cable and its tension;
- ``over_tension``: a measured tension above `t_max` (the pretension overshoots,
  or a cable is caught): brake at once;
- ``slack``: a cable that had reached floor - margin falls below `slack` (it lost
  its load after it was up): brake at once;
- ``sensor``: a non-finite tension: brake at once.

The margin allows for the load cells' offsets (+-2 N, hardware.yaml); the floor
check reads the tensions through a first-order low-pass (`filter_time`) so that
their noise (1 N RMS per sample) does not restart the dwell (the slack and
over-tension checks read the raw samples).
`PretensionStart.update(t, tensions)` returns a `StartDecision`; the caller holds
the reference while `hold` is True and brakes when `failed` is True.

Two independent users: the controller's start (cdlr_control.pretension_start, which
also winds the cables up) and the supervisor's arming (cdlr_safety.supervision: the
index rule applies once the robot is pretensioned), each with its own instance and
parameters; hence it lives here, below both.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PRETENSIONING = 'pretensioning'
READY = 'ready'
FAILED = 'failed'


@dataclass(frozen=True)
class PretensionStartParams:
    floor: float = 25.0     # N, the planned floor (the controller's limb_floor)
    margin: float = 3.0     # N, floor - margin counts as pretensioned: load-cell offset 2 N + 1 N noise [chosen]
    dwell: float = 0.5      # s, every cable above floor - margin this long before motion [chosen]
    timeout: float = 5.0    # s from the first sample to pretensioned, else brake [chosen]
    t_max: float = 100.0    # N, a measured tension above this during the start brakes [chosen: 5x the plan]
    slack: float = 1.0      # N, a cable that was up and falls below this brakes (the supervisor's slack level)
    filter_time: float = 0.05  # s, low-pass of the floor check: 1 N RMS at 1 kHz -> about 0.1 N [chosen]

    def __post_init__(self):
        for name in ('floor', 'margin', 'dwell', 'timeout', 't_max', 'slack', 'filter_time'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f'{name} = {v!r}: must be a finite number >= 0')
        if not self.floor - self.margin > self.slack:
            raise ValueError(f'floor - margin = {self.floor - self.margin:g} N must be above slack = {self.slack:g} N')
        if not self.t_max > self.floor:
            raise ValueError(f't_max = {self.t_max:g} N must be above floor = {self.floor:g} N')
        if not self.timeout > self.dwell:
            raise ValueError(f'timeout = {self.timeout:g} s must be longer than dwell = {self.dwell:g} s')


@dataclass(frozen=True)
class StartDecision:
    state: str              # pretensioning | ready | failed
    reason: str = ''        # failed: timeout | over_tension | slack | sensor
    detail: str = ''        # which cable, what tension, when
    lowest: float = math.nan  # N, the lowest measured tension of this sample

    @property
    def hold(self) -> bool:
        """Hold the reference at the start pose (no motion yet)."""
        return self.state != READY

    @property
    def failed(self) -> bool:
        return self.state == FAILED


class PretensionStart:
    """The start procedure's state: update(t, tensions) per sample; the decision latches once ready or failed."""

    def __init__(self, params: PretensionStartParams | None = None):
        self.params = params or PretensionStartParams()
        self.t_first: float | None = None
        self.above_since: float | None = None    # since when every cable is above floor - margin
        self.reached = np.zeros(0, dtype=bool)   # per cable: has it been above floor - margin
        self.decision = StartDecision(PRETENSIONING)
        self.ready_time: float | None = None
        self.filtered: np.ndarray | None = None   # N, the low-passed tensions of the floor check
        self._last_t: float | None = None

    def update(self, t: float, tensions) -> StartDecision:
        if self.decision.state != PRETENSIONING:
            return self.decision
        p = self.params
        T = np.asarray(tensions, dtype=float).ravel()
        if self.t_first is None:
            self.t_first = float(t)
            self.reached = np.zeros(T.size, dtype=bool)
        if T.size == 0 or not np.all(np.isfinite(T)):
            return self.fail('sensor', f'non-finite tension at t = {t:.3f} s: {T.tolist()}', math.nan)
        self._filter(float(t), T)
        lowest = float(np.min(T))
        high = int(np.argmax(T))
        if T[high] > p.t_max:
            return self.fail('over_tension', f'cable {high + 1} at {T[high]:.1f} N > {p.t_max:g} N '
                              f'at t = {t:.3f} s', lowest)
        up = self.filtered >= p.floor - p.margin
        dropped = self.reached & (T < p.slack)
        if np.any(dropped):
            c = int(np.flatnonzero(dropped)[0])
            return self.fail('slack', f'cable {c + 1} fell to {T[c]:.1f} N < {p.slack:g} N after it had '
                              f'reached {p.floor - p.margin:g} N, at t = {t:.3f} s', lowest)
        self.reached |= up
        if np.all(up):
            if self.above_since is None:
                self.above_since = float(t)
            if t - self.above_since >= p.dwell - 1e-12:
                self.ready_time = float(t)
                self.decision = StartDecision(READY, '', f'every cable >= {p.floor - p.margin:g} N for '
                                              f'{p.dwell:g} s at t = {t:.3f} s', lowest)
                return self.decision
        else:
            self.above_since = None
        if t - self.t_first >= p.timeout:
            j = int(np.argmin(self.filtered))
            since = ('' if self.above_since is None else
                     f', every cable up only since t = {self.above_since:.3f} s (dwell {p.dwell:g} s)')
            return self.fail('timeout', f'not pretensioned after {p.timeout:g} s: cable {j + 1} at '
                              f'{self.filtered[j]:.1f} N (filtered), floor - margin {p.floor - p.margin:g} N'
                              + since, lowest)
        return StartDecision(PRETENSIONING, '', '', lowest)

    def _filter(self, t: float, T: np.ndarray) -> None:
        if self.filtered is None or self.filtered.shape != T.shape:
            self.filtered, self._last_t = T.copy(), t
            return
        dt = max(0.0, t - self._last_t)
        self._last_t = t
        a = 1.0 if self.params.filter_time == 0.0 else 1.0 - math.exp(-dt / self.params.filter_time)
        self.filtered += a * (T - self.filtered)

    def fail(self, reason: str, detail: str, lowest: float) -> StartDecision:
        """Latch a failure: its own checks', or the caller's (e.g. the controller's 'plan')."""
        self.decision = StartDecision(FAILED, reason, detail, lowest)
        return self.decision
