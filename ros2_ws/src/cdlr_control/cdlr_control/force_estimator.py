"""Interaction-force estimate from the tension sensors (control.md, "Outer loop").

The robot has no force sensor at the cuff. From the end-effector's equation
of motion m P'' = sum_i (T_i + t_ei) u_i + m g + F,

    F_hat = m P'' - sum_i (T_i + t_ei) u_i - m g,

with T_i the measured tensions, t_ei the (modelled) elastic-element forces,
u_i the cable directions at the position estimate, and P'' from a filtered
differentiator of the position estimate (a second-order state-variable
filter: P'' is its internal acceleration, so the estimate is band-limited to
`accel_cutoff`); the result is low-pass filtered (`order` = 2 cascaded
first-order sections by default, each exact-discretised at `cutoff`: the
cable-mass modes at 18-60 Hz make the raw estimate ring by several newtons
for a vibration of a few hundredths of a millimetre, m omega^2 x). `accel_source = 'reference'` uses the commanded
acceleration X_c'' instead (the inner loop tracks it closely; less noise),
'none' drops the inertial term (quasi-static estimate).

The position estimate from the encoders is cdlr_model.kinematics.EncoderPoseEstimator.
"""
from __future__ import annotations

import math

import numpy as np

from cdlr_model.validation import check_choice

ACCEL_SOURCES = ('measured', 'reference', 'none')
FILTER_ORDERS = (1, 2)           # cascaded first-order sections of the F_hat low-pass


class SecondOrderDifferentiator:
    """p'' = w^2 (u - p) - 2 zeta w p' (semi-implicit Euler, substepped): filtered p, p', p''.

    Transfer function from u to p: w^2 / (s^2 + 2 zeta w s + w^2); p' and p''
    are the band-limited first and second derivatives of u.
    """

    def __init__(self, dt: float, cutoff_hz: float, zeta: float = 0.8, dim: int = 3):
        self.dt = float(dt)
        self.w = 2.0 * math.pi * float(cutoff_hz)
        self.zeta = float(zeta)
        self.dim = dim
        self.p = None
        self.v = [0.0] * dim
        self.a = [0.0] * dim
        # keep w h <= 0.2 for accuracy/stability of the explicit part
        self.n_sub = max(1, int(math.ceil(self.w * self.dt / 0.2)))

    def reset(self, u) -> None:
        self.p = [float(x) for x in u]
        self.v = [0.0] * self.dim
        self.a = [0.0] * self.dim

    def update(self, u) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.p is None:
            self.reset(u)
            return np.array(self.p), np.array(self.v), np.array(self.a)
        h = self.dt / self.n_sub
        w2, c = self.w * self.w, 2.0 * self.zeta * self.w
        p, v, a = self.p, self.v, self.a
        inv_dt = 1.0 / self.dt
        for i in range(self.dim):
            ui = float(u[i])
            pi, vi = p[i], v[i]
            v0 = vi
            for _ in range(self.n_sub):
                vi += h * (w2 * (ui - pi) - c * vi)
                pi += h * vi
            # the mean acceleration over the period (unbiased for a held, stepwise input)
            p[i], v[i], a[i] = pi, vi, (vi - v0) * inv_dt
        return np.array(p), np.array(v), np.array(a)


class LowPass:
    """First-order low-pass, exact discretisation y += (1 - e^{-2 pi fc dt}) (u - y)."""

    def __init__(self, dt: float, cutoff_hz: float):
        self.set(dt, cutoff_hz)
        self.y = None

    def set(self, dt: float, cutoff_hz: float) -> None:
        self.dt = float(dt)
        self.cutoff = float(cutoff_hz)
        self.alpha = 1.0 if math.isinf(cutoff_hz) else 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt)

    def reset(self, u=None) -> None:
        self.y = None if u is None else [float(x) for x in u]

    def update(self, u) -> np.ndarray:
        if self.y is None:
            self.y = [float(x) for x in u]
        else:
            al = self.alpha
            y = self.y
            for i in range(len(y)):
                y[i] += al * (float(u[i]) - y[i])
        return np.array(self.y)


class ForceEstimator:
    """F_hat = m P'' - sum (T_i + t_ei) u_i - m g, low-pass filtered."""

    def __init__(self, config, dt: float, cutoff: float = 5.0, accel_cutoff: float = 10.0,
                 accel_source: str = 'measured', mass: float | None = None, order: int = 2):
        check_choice('force_accel_source', accel_source, ACCEL_SOURCES)
        self.config = config
        self.b = np.array(config.pulleys, dtype=float)
        self._b = [tuple(float(v) for v in row) for row in self.b]
        self.mass = float(config.total_mass if mass is None else mass)
        self.g = np.asarray(config.gravity_vector, dtype=float)
        self.elastic = config.elastic
        # a calibrated robot file: the cables pull toward where they leave the swivelling pulleys
        self._frames = None
        if getattr(config, 'calibration', None) is not None and config.pulley_radius > 0:
            from cdlr_model.pulleys import PulleySet, pulley_frames
            self._frames = np.repeat(pulley_frames(config.pulley_entry), len(self._b), axis=0)
            self._pulley_set = PulleySet(self.b, self._frames, config.pulley_radius)
        self.accel_source = accel_source
        self.diff = SecondOrderDifferentiator(dt, accel_cutoff)
        check_choice('force_filter_order', order, FILTER_ORDERS)
        self.order = order
        self.lpf = LowPass(dt, cutoff)
        self.lpf2 = LowPass(dt, cutoff) if order == 2 else None
        self.raw = np.zeros(3)
        self.value = np.zeros(3)
        self.acc = np.zeros(3)

    def reset(self) -> None:
        self.diff.p = None
        self.lpf.reset()
        if self.lpf2 is not None:
            self.lpf2.reset()

    def set_cutoff(self, dt: float, cutoff: float) -> None:
        self.lpf.set(dt, cutoff)
        if self.lpf2 is not None:
            self.lpf2.set(dt, cutoff)

    def cable_force(self, P, tensions, V=None) -> np.ndarray:
        """sum_i (T_i + t_ei) u_i at P (physical elastic sign: the real springs)."""
        px, py, pz = (float(v) for v in P)
        el = self.elastic
        fx = fy = fz = 0.0
        u_pulley = None
        if self._frames is not None:
            u_pulley = self._pulley_set.geometry(px, py, pz)[1]
        for i in range(4):
            bx, by, bz = self._b[i]
            dx, dy, dz = bx - px, by - py, bz - pz
            L = math.sqrt(dx * dx + dy * dy + dz * dz)
            ux, uy, uz = dx / L, dy / L, dz / L
            if u_pulley is not None:
                ux, uy, uz = u_pulley[i]
            f = float(tensions[i])
            if el is not None:
                f += el.stiffness * (L - el.free_length)
                if V is not None and el.damping:
                    f -= el.damping * (ux * V[0] + uy * V[1] + uz * V[2])
            fx += f * ux; fy += f * uy; fz += f * uz
        return np.array([fx, fy, fz])

    def update(self, P, tensions, reference_acceleration=None) -> np.ndarray:
        Pf, Vf, Af = self.diff.update(P)
        if self.accel_source == 'measured':
            acc = Af
        elif self.accel_source == 'reference' and reference_acceleration is not None:
            acc = np.asarray(reference_acceleration, dtype=float)
        else:
            acc = np.zeros(3)
        self.acc = acc
        self.raw = self.mass * acc - self.cable_force(P, tensions, Vf) - self.mass * self.g
        y = self.lpf.update(self.raw)
        if self.lpf2 is not None:
            y = self.lpf2.update(y)
        self.value = y
        return self.value.copy()
