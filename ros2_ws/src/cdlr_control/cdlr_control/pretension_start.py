"""The controller's start on a limb: from hanging to pretensioned, before any motion (ROS-free).

The check (PretensionStart: every measured tension above floor - margin for a dwell,
its timeout, over-tension, slack and sensor checks) is cdlr_model.pretension_check's,
shared with the supervisor's arming. `TensionRamp` is how the cables get there: the
drives in torque mode (no velocity loop: on the 500-line encoder it slackens hanging
cables, docs/fidelity.md) wind each cable from its first measured tension to the plan
over `ramp` s, with an integral of the measured tension error (the drum friction,
0.25 N m = 6 N at the cable, would otherwise eat the ramp). Pretensioning barely turns
the drums (10 N more stretch 55 um of a 0.6 m cable: 1.4 mrad, under one count of
3.1 mrad), so there is no position to close a loop on; the tensions are what it closes on.
FsmvaController runs both with limb_start (cdlr_control.controller).
"""
from __future__ import annotations

import numpy as np

from cdlr_model.pretension_check import (  # noqa: F401 - the controller's start re-exports the check
    FAILED,
    PRETENSIONING,
    READY,
    PretensionStart,
    PretensionStartParams,
    StartDecision,
)


class TensionRamp:
    """Torque-mode pretension: torque(t, tensions) = r (T_ref(t) + I), T_ref from the first tensions to the plan."""

    def __init__(self, plan, radius, ramp: float = 1.0, gain: float = 20.0, max_correction: float = 10.0):
        self.plan = np.asarray(plan, dtype=float).ravel()
        self.radius = np.broadcast_to(np.asarray(radius, dtype=float), self.plan.shape).copy()
        if not (np.all(np.isfinite(self.plan)) and np.all(self.radius > 0)):
            raise ValueError(f'plan {self.plan.tolist()} / radius {self.radius.tolist()}: finite, radius > 0')
        if not (ramp >= 0.0 and gain >= 0.0 and max_correction >= 0.0):
            raise ValueError('ramp, gain and max_correction must be >= 0')
        self.ramp, self.gain, self.max_correction = float(ramp), float(gain), float(max_correction)
        self.t0: float | None = None
        self.T0: np.ndarray | None = None
        self.integral = np.zeros_like(self.plan)     # N, the integral correction
        self._last_t: float | None = None

    def reference(self, t: float) -> np.ndarray:
        a = 1.0 if self.ramp == 0.0 else min(1.0, max(0.0, (t - self.t0) / self.ramp))
        return self.T0 + a * (self.plan - self.T0)

    def torque(self, t: float, tensions) -> np.ndarray:
        T = np.asarray(tensions, dtype=float).ravel()
        if self.t0 is None:
            self.t0, self.T0, self._last_t = float(t), T.copy(), float(t)
        T_ref = self.reference(t)
        dt = max(0.0, float(t) - self._last_t)
        self._last_t = float(t)
        self.integral = np.clip(self.integral + self.gain * dt * (T_ref - T), -self.max_correction,
                                self.max_correction)
        return self.radius * (T_ref + self.integral)
