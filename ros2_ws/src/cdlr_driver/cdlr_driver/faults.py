"""Fault models the simulated driver applies to its plant and sensor outputs (ROS-free).

Set at run time through the driver's dynamic parameters `fault.*`
(rcl_interfaces SetParameters on /cdlr_driver/set_parameters, or
`ros2 param set /cdlr_driver fault.cable_break 2`):

    fault.cable_break          0 | 1..4   that cable breaks: its force is 0 in the plant
                                          (the load cell then reads ~0 + noise), its drum runs unloaded
    fault.tracker_occlusion    bool       no optical-tracker messages at all
    fault.tracker_freeze       bool       tracker messages keep coming (new stamps) with the last value
    fault.encoder_freeze       bool       published encoder position/velocity stop changing
    fault.nan_burst            '' | encoders | tensions | optical_position
                                          that topic's values are NaN for fault.nan_burst_duration
                                          (sensor time) from the moment it is set
    fault.nan_burst_duration   s          length of a NaN burst

Clearing a fault (0 / false / '') restores the healthy model; a broken cable
is "repaired" (its original reference length restored) so tests can reuse a
process, which a real robot of course cannot.
"""
from __future__ import annotations

import math

import numpy as np

NAN_TARGETS = ('', 'encoders', 'tensions', 'optical_position')


class FaultModel:
    """Holds the active faults and applies them; every method is cheap when nothing is active."""

    def __init__(self):
        self.cable_break = 0
        self.tracker_occlusion = False
        self.tracker_freeze = False
        self.encoder_freeze = False
        self.nan_burst = ''
        self.nan_burst_duration = 0.05
        self.nan_until = -math.inf
        self._frozen_tracker = None
        self._frozen_encoders = None
        self.injected: dict[str, float] = {}  # fault -> sensor time it was set (for reports)

    # ---- configuration -----------------------------------------------------
    def set(self, name: str, value, t: float, plant=None) -> None:
        """Apply one validated `fault.<name>` change at sensor time t."""
        if name == 'cable_break':
            self.cable_break = int(value)
            if plant is not None:
                self._apply_cable_break(plant)
        elif name == 'tracker_occlusion':
            self.tracker_occlusion = bool(value)
        elif name == 'tracker_freeze':
            self.tracker_freeze = bool(value)
            if not value:
                self._frozen_tracker = None
        elif name == 'encoder_freeze':
            self.encoder_freeze = bool(value)
            if not value:
                self._frozen_encoders = None
        elif name == 'nan_burst':
            if value not in NAN_TARGETS:
                raise ValueError(f"parameter 'fault.nan_burst' = {value!r}: expected one of {list(NAN_TARGETS)}")
            self.nan_burst = value
            self.nan_until = t + self.nan_burst_duration if value else -math.inf
        elif name == 'nan_burst_duration':
            self.nan_burst_duration = float(value)
            if self.nan_burst:
                self.nan_until = t + self.nan_burst_duration
        else:
            raise ValueError(f"unknown fault '{name}'")
        if value:
            self.injected[name] = t
        else:
            self.injected.pop(name, None)

    def active(self) -> list[str]:
        out = []
        if self.cable_break:
            out.append(f'cable_break={self.cable_break}')
        if self.tracker_occlusion:
            out.append('tracker_occlusion')
        if self.tracker_freeze:
            out.append('tracker_freeze')
        if self.encoder_freeze:
            out.append('encoder_freeze')
        if self.nan_burst:
            out.append(f'nan_burst={self.nan_burst}')
        return out

    # ---- plant -------------------------------------------------------------
    def _apply_cable_break(self, plant) -> None:
        plant.set_broken_cable(self.cable_break or None)

    # ---- sensors -----------------------------------------------------------
    def _nan(self, target: str, t: float) -> bool:
        return self.nan_burst == target and t < self.nan_until

    def tracker(self, samples: list, t: float) -> list:
        """Filter the due tracker samples [(t_meas, P)]."""
        if self.tracker_occlusion:
            return []
        if self.tracker_freeze:
            out = []
            for t_meas, P in samples:
                if self._frozen_tracker is None:
                    self._frozen_tracker = np.array(P, dtype=float)
                out.append((t_meas, self._frozen_tracker.copy()))
            samples = out
        if self._nan('optical_position', t):
            samples = [(t_meas, np.full(3, np.nan)) for t_meas, _ in samples]
        return samples

    def tensions(self, T, t: float):
        if self._nan('tensions', t):
            return np.full(len(T), np.nan)
        return T

    def encoders(self, theta, omega, t: float):
        if self.encoder_freeze:
            if self._frozen_encoders is None:
                self._frozen_encoders = (np.array(theta, dtype=float), np.array(omega, dtype=float))
            theta, omega = (v.copy() for v in self._frozen_encoders)
        if self._nan('encoders', t):
            theta, omega = np.full(len(theta), np.nan), np.full(len(omega), np.nan)
        return theta, omega
