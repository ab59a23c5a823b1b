"""Cable kinematics of the point-mass CDLR (model.md, "Kinematics").

Conventions: L_i = b_i - P, u_i = (b_i - P) / |b_i - P| points from P toward
its pulley; J (4x3) has rows -u_i^T so that dL/dt = J dP/dt; the drum angle is
winding-positive, L_i = L_i0 - r theta_i.

Every function accepts one pose P of shape (3,) or a batch of shape (..., 3)
and broadcasts over the leading axes.

A robot file with a `calibration` section (cdlr_model.config.CalibrationConfig) makes
Kinematics the calibrated model: a radius per drum, the identified reference lengths,
and the lengths over the swivelling pulleys of geometry.pulley_radius (cdlr_model.pulleys:
the calibrated anchors are that model's). Without one it is the nominal point model.
"""
from __future__ import annotations

import math

import numpy as np

from .config import RobotConfig
from .linalg3 import least_squares_step
from .pulleys import PulleySet, pulley_frames, pulley_geometry


class KinematicsError(ValueError):
    """A pose where the kinematics are undefined (P at a pulley, no convergence)."""


def cable_vectors(pulleys: np.ndarray, P: np.ndarray) -> np.ndarray:
    """b_i - P, shape (..., 4, 3)."""
    P = np.asarray(P, dtype=float)
    return pulleys - P[..., None, :]


def cable_lengths(pulleys: np.ndarray, P: np.ndarray) -> np.ndarray:
    """|b_i - P|, shape (..., 4)."""
    return np.linalg.norm(cable_vectors(pulleys, P), axis=-1)


def unit_vectors(pulleys: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(u, L): unit vectors from P toward the pulleys (..., 4, 3) and lengths (..., 4)."""
    vec = cable_vectors(pulleys, P)
    lengths = np.linalg.norm(vec, axis=-1)
    if np.any(lengths <= 1e-12):
        raise KinematicsError('end-effector position coincides with a pulley: cable direction undefined')
    return vec / lengths[..., None], lengths


def jacobian(pulleys: np.ndarray, P: np.ndarray) -> np.ndarray:
    """J with rows -u_i^T (..., 4, 3), so that dL/dt = J dP/dt."""
    u, _ = unit_vectors(pulleys, P)
    return -u


def length_rates(pulleys: np.ndarray, P: np.ndarray, dP: np.ndarray) -> np.ndarray:
    """dL/dt = -u_i . dP/dt, shape (..., 4)."""
    u, _ = unit_vectors(pulleys, P)
    return -np.einsum('...ij,...j->...i', u, np.asarray(dP, dtype=float))


def length_accelerations(pulleys: np.ndarray, P: np.ndarray, dP: np.ndarray,
                         ddP: np.ndarray) -> np.ndarray:
    """d2L/dt2 = -u . ddP + (|dP|^2 - (u . dP)^2) / L, shape (..., 4)."""
    u, L = unit_vectors(pulleys, P)
    dP = np.asarray(dP, dtype=float)
    udp = np.einsum('...ij,...j->...i', u, dP)
    speed2 = np.sum(dP * dP, axis=-1)[..., None]
    return -np.einsum('...ij,...j->...i', u, np.asarray(ddP, dtype=float)) + (speed2 - udp ** 2) / L


class Kinematics:
    """Inverse/forward kinematics between P and the drum angles of one robot.

    The reference lengths L_i0 are the cable lengths at drum angle 0; by default
    the lengths at `home` (the pose where the encoders were zeroed).
    """

    def __init__(self, config: RobotConfig, home: np.ndarray | None = None,
                 reference_lengths: np.ndarray | None = None):
        self.pulleys = np.array(config.pulleys, dtype=float)
        cal = config.calibration
        # r: a number (nominal) or one per drum (calibrated); pulley_radius 0 = the point model
        self.r = float(config.drum_radius) if cal is None else np.array(cal.drum_radii, dtype=float)
        self.pulley_radius = 0.0 if cal is None else float(config.pulley_radius)
        self.frames = (np.repeat(pulley_frames(config.pulley_entry), self.pulleys.shape[0], axis=0)
                       if self.pulley_radius > 0 else None)
        self._b = [tuple(row) for row in self.pulleys.tolist()]
        self._pulley_set = (PulleySet(self.pulleys, self.frames, self.pulley_radius)
                            if self.frames is not None else None)
        if reference_lengths is None and cal is not None:
            reference_lengths = cal.reference_lengths
        if reference_lengths is None:
            if home is None:
                home = default_home(config)
            reference_lengths = cable_lengths(self.pulleys, np.asarray(home, dtype=float))
        self.L0 = np.asarray(reference_lengths, dtype=float).copy()

    @property
    def over_pulleys(self) -> bool:
        """True when the lengths run over swivelling pulleys (a calibrated robot with pulley_radius > 0)."""
        return self.frames is not None

    def geometry(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u, L): unit vectors from P toward where each cable leaves its pulley, and the lengths."""
        if self.frames is None:
            return unit_vectors(self.pulleys, P)
        L, u, _ = pulley_geometry(self.pulleys, self.frames, self.pulley_radius, P)
        return u, L

    def jacobian(self, P: np.ndarray) -> np.ndarray:
        """J (4x3), dL/dt = J dP/dt."""
        return -self.geometry(P)[0]

    def pose_geometry(self, x: float, y: float, z: float) -> tuple[list, list]:
        """(L, J) at one pose in plain floats: the lengths and the rows dL_i/dP (Gauss-Newton's path)."""
        if self._pulley_set is not None:
            L, u, _ = self._pulley_set.geometry(x, y, z)
            return L, [(-ux, -uy, -uz) for ux, uy, uz in u]
        Ls, jac = [], []
        for bx, by, bz in self._b:
            dx, dy, dz = bx - x, by - y, bz - z
            L = math.sqrt(dx * dx + dy * dy + dz * dz)
            Ls.append(L)
            jac.append((-dx / L, -dy / L, -dz / L))
        return Ls, jac

    # --- inverse kinematics ------------------------------------------------
    def lengths(self, P: np.ndarray) -> np.ndarray:
        return self.geometry(P)[1] if self.frames is not None else cable_lengths(self.pulleys, P)

    def drum_angles(self, P: np.ndarray) -> np.ndarray:
        """theta_i = (L_i0 - L_i(P)) / r_i (winding positive)."""
        return (self.L0 - self.lengths(P)) / self.r

    def drum_rates(self, P: np.ndarray, dP: np.ndarray) -> np.ndarray:
        """dtheta/dt = -(1/r) dL/dt."""
        if self.frames is not None:
            return -np.einsum('...ij,...j->...i', self.jacobian(P), dP) / self.r
        return -length_rates(self.pulleys, P, dP) / self.r

    def drum_accelerations(self, P, dP, ddP) -> np.ndarray:
        return -length_accelerations(self.pulleys, P, dP, ddP) / self.r

    def lengths_from_angles(self, theta: np.ndarray) -> np.ndarray:
        return self.L0 - self.r * np.asarray(theta, dtype=float)

    # --- forward kinematics ------------------------------------------------
    def forward(self, lengths: np.ndarray, guess: np.ndarray | None = None,
                tol: float = 1e-12, max_iter: int = 50) -> np.ndarray:
        """P from four measured lengths, Gauss-Newton least squares.

        Minimises sum_i (|b_i - P| - L_i)^2. Converges in a few iterations from
        the last estimate; raises KinematicsError if it does not.
        """
        lengths = np.asarray(lengths, dtype=float)
        if lengths.shape != (self.pulleys.shape[0],) or not np.all(np.isfinite(lengths)):
            raise KinematicsError(f'forward kinematics needs {self.pulleys.shape[0]} finite lengths, got {lengths!r}')
        P = np.array(guess if guess is not None else self._centroid_guess(), dtype=float)
        l = lengths.tolist()  # noqa: E741 - the symbol of the equations
        px, py, pz = P.tolist()
        # Gauss-Newton in plain floats (3x3 normal equations); lstsq below where J^T J is singular
        for _ in range(max_iter):
            try:
                L, jac = self.pose_geometry(px, py, pz)
            except (ZeroDivisionError, ValueError):          # P on a pulley (or its axis): lstsq's turn
                step = None
            else:
                step = least_squares_step(jac, [a - b for a, b in zip(L, l)])
            if step is None or not math.isfinite(step[0] + step[1] + step[2]):
                P = np.array([px, py, pz])
                break
            px, py, pz = px - step[0], py - step[1], pz - step[2]
            if math.sqrt(step[0] * step[0] + step[1] * step[1] + step[2] * step[2]) < tol:
                return np.array([px, py, pz])
        else:
            if math.sqrt(step[0] * step[0] + step[1] * step[1] + step[2] * step[2]) < 1e-9:
                return np.array([px, py, pz])
            raise KinematicsError(f'forward kinematics did not converge for lengths {lengths.tolist()}')
        for _ in range(max_iter):
            u, L = self.geometry(P)
            residual = L - lengths
            J = -u                                   # dL/dP
            step, *_ = np.linalg.lstsq(J, -residual, rcond=None)
            P = P + step
            if np.linalg.norm(step) < tol:
                return P
        if np.linalg.norm(step) < 1e-9:
            return P
        raise KinematicsError(f'forward kinematics did not converge for lengths {lengths.tolist()}')

    def forward_from_angles(self, theta: np.ndarray, guess: np.ndarray | None = None) -> np.ndarray:
        return self.forward(self.lengths_from_angles(theta), guess)

    def _centroid_guess(self) -> np.ndarray:
        c = self.pulleys.mean(axis=0)
        return c - np.array([0.0, 0.0, 0.3])


def default_home(config: RobotConfig) -> np.ndarray:
    """The pose where the encoders are zeroed: centre of the box at z = 0.5 m."""
    cx, cy = config.workspace_center_xy
    return np.array([cx, cy, 0.5])


class EncoderPoseEstimator:
    """P (and dP/dt) from the drum angles: forward kinematics warm-started at the previous estimate.

    iterations=None solves to convergence each update (Kinematics.forward: the
    supervisor's independent estimate); iterations=k takes k Gauss-Newton steps
    in plain floats (4 cables, 3x3 normal equations, ~10 us a step): one step
    from the previous estimate is enough at the control rate, the motion per
    period being < 1 mm and the error quadratic (the controller). With
    `tensions`, the paid-out lengths are corrected for the cable stretch,
    L_i = l_i (1 + T_i / EA). With `omega`, dP/dt = J^+ dL/dt, dL = -r omega.
    """

    def __init__(self, kinematics: Kinematics, initial_guess: np.ndarray | None = None,
                 iterations: int | None = None, cable_ea: float | None = None):
        self.kin = kinematics
        self.P = None if initial_guess is None else np.asarray(initial_guess, dtype=float).copy()
        self.iterations = iterations
        self.ea = cable_ea

    def update(self, theta, omega=None, tensions=None) -> tuple[np.ndarray, np.ndarray | None]:
        lengths = self.kin.lengths_from_angles(theta)
        if tensions is not None:
            if self.ea is None:
                raise ValueError('stretch correction needs cable_ea')
            T = np.asarray(tensions, dtype=float)
            lengths = lengths * (1.0 + np.where(T > 0.0, T, 0.0) / self.ea)
        if self.iterations is None or self.P is None:
            P = self.kin.forward(lengths, self.P)
        else:
            P = self._steps(lengths)
        self.P = P
        if omega is None:
            return P, None
        # dP/dt = J^+ dL/dt (normal equations; lstsq where J^T J is singular)
        dL = (-self.kin.r * np.asarray(omega, dtype=float)).tolist()
        _, jac = self.kin.pose_geometry(*P.tolist())
        V = least_squares_step(jac, dL)
        if V is None:
            J = self.kin.jacobian(P) if self.kin.over_pulleys else jacobian(self.kin.pulleys, P)
            V, *_ = np.linalg.lstsq(J, dL, rcond=None)
            return P, V
        return P, np.array(V)

    def _steps(self, lengths) -> np.ndarray:
        """`iterations` Gauss-Newton steps from the previous estimate (plain floats, either model)."""
        l = [float(v) for v in lengths]  # noqa: E741 - the symbol of the equations
        px, py, pz = (float(v) for v in self.P)
        for _ in range(self.iterations):
            L, jac = self.kin.pose_geometry(px, py, pz)
            step = least_squares_step(jac, [a - b for a, b in zip(L, l)])
            if step is None:
                break
            px, py, pz = px - step[0], py - step[1], pz - step[2]
        if math.isfinite(px + py + pz):
            return np.array([px, py, pz])
        return self.P.copy()
