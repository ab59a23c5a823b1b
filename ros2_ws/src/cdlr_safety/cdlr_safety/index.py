"""Safety performance factors, S_struc and S_use = S_index (safety.md).

Two entry points on SafetyEvaluator:

* evaluate(P, tensions, speed): the running system; tensions are the measured
  cable tensions, the stiffness is computed from them.
* evaluate_pose(P, speed, external_force): offline analysis; tensions come
  from the minimum-variance distribution (cdlr_model.statics) under
  external_force (default config.analysis_external_force).

Both are vectorised over (..., 3) poses. A single pose ((3,) P, scalar speed)
takes a pure-Python fast path (tens of microseconds; the vectorised path costs
~0.5 ms of numpy overhead on one pose) that is tested to agree with the
vectorised one.

Factors (b* = pulley of the smallest-tension cable; ties -> lowest index):

    tan theta(X) = (z_b* - z_X) / (horizontal distance X -> b*), capped at
                   tan_cap (default 1e3, 0.06 deg from vertical) so that a
                   point directly below b* gives a large finite value
    Q = (centre x, centre y, z_P) of the workspace box, M = (centre x,
    centre y, upper_surface_z)
    phi_Ph = tan theta_P / tan theta_Q     phi_Pv = tan theta_M / tan theta_Q
    phi_TP = T^P_min / T^P_max             phi_T  = T^P_min / T^min_max
    phi_KP = sigma_Pmin / sigma_Pmax       phi_K  = sigma_Pmin / sigma^min_max
    S_struc = (eta_TP phi_TP + eta_KP phi_KP) (eta_T phi_T + eta_K phi_K) * B_pos
    f(v) = clip(1 - |v| / v_max, 0, 1),    index = S_use = clip(S_struc f(v), 0, 1)

Position bracket B_pos by pairing (config.safety_pairing, overridable):
    'bm'    (default, BM paper):  eta_Pv phi_Pv + eta_Ph phi_Ph
    'fsmva' (FSMVA paper formula): eta_Pv (tan theta_P / tan theta_Q) + eta_Ph phi_Ph
            = (eta_Pv + eta_Ph) phi_Ph, i.e. the height term phi_Pv drops out.

Index 0 with a reason (first match in this priority order):
    'non_finite'   NaN/inf in P, tensions or speed
    'infeasible'   (evaluate_pose only) no tensions within [T_min, T_max] hold P
    'degenerate'   P on a pulley, at/above the height of b*, or singular K
    'slack'        T^P_min < slack_threshold (default 1 N) or T^P_min <= 0
    'over_tension' T^P_max > T_max (+ tension_tolerance)
    'over_speed'   |v| >= v_max (f(v) = 0)
For these reasons except 'over_speed', s_struc is reported as 0 too (two
negative brackets must never multiply into a positive S_struc); the individual
factors are still reported (NaN where undefined) for diagnostics and maps.
Reasons are vectorised: `reason_code` is an int array indexing REASONS, and
`reason` the matching numpy str array ('' when ok); scalars for one pose.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from cdlr_model.config import SAFETY_PAIRINGS, RobotConfig
from cdlr_model.statics import cable_geometry, distribute_tensions, elastic_forces, resolve_elastic_sign
from cdlr_model.stiffness import stiffness_matrix, stiffness_singular_values

from .workspace import workspace_constants

REASONS = ('', 'non_finite', 'infeasible', 'degenerate', 'slack', 'over_tension', 'over_speed')
REASON_CODES = {name: code for code, name in enumerate(REASONS)}
OK, NON_FINITE, INFEASIBLE, DEGENERATE, SLACK, OVER_TENSION, OVER_SPEED = range(len(REASONS))
_REASON_ARRAY = np.array(REASONS)

TAN_THETA_CAP = 1e3          # cap of tan theta directly below b* (documented above)
DEFAULT_SLACK_THRESHOLD = 1.0  # N; below this a measured cable is treated as slack
_LENGTH_EPS = 1e-9


@dataclass(frozen=True)
class SafetyEvaluation:
    """All factors of one evaluation; floats/str for one pose, arrays for a batch."""
    index: Any          # S_use = S_index in [0, 1]
    s_struc: Any        # structural safety (0 where a structural reason applies)
    f_v: Any            # speed factor f(v)
    phi_TP: Any
    phi_T: Any
    phi_KP: Any
    phi_K: Any
    phi_Pv: Any
    phi_Ph: Any
    t_min_p: Any        # T^P_min
    t_max_p: Any        # T^P_max
    sigma_min: Any      # sigma_Pmin
    sigma_max: Any      # sigma_Pmax
    reason: Any         # '' when ok, else one of REASONS
    reason_code: Any    # int index into REASONS
    weakest_cable: Any  # 0-based index of b* (cable with the smallest tension), -1 if undefined
    feasible: Any       # bool; evaluate(): True unless non-finite input

    def as_dict(self) -> dict:
        """Plain dict (arrays converted to lists) for JSON / diagnostics."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
        return out


def _coerce_constants(constants) -> tuple[float, float]:
    if hasattr(constants, 't_min_max'):
        t, s = constants.t_min_max, constants.sigma_min_max
    elif isinstance(constants, dict):
        t, s = constants['t_min_max'], constants['sigma_min_max']
    else:
        t, s = constants
    t, s = float(t), float(s)
    if not (math.isfinite(t) and t > 0 and math.isfinite(s) and s > 0):
        raise ValueError(f'workspace constants must be finite and positive, got T^min_max={t}, '
                         f'sigma^min_max={s}')
    return t, s


class SafetyEvaluator:
    """Evaluates the safety index of one robot configuration.

    constants: WorkspaceConstants, (t_min_max, sigma_min_max) or dict; None
    computes them by the workspace scan (cached, see workspace.py) with the
    same elastic sign and config.analysis_external_force.
    """

    def __init__(self, config: RobotConfig, constants=None, *, elastic_sign: str | None = None,
                 pairing: str | None = None, slack_threshold: float = DEFAULT_SLACK_THRESHOLD,
                 tan_cap: float = TAN_THETA_CAP, tension_tolerance: float = 1e-6,
                 resolution: float = 0.01):
        self.config = config
        self.sign = resolve_elastic_sign(config, elastic_sign)
        self.elastic_sign = 'physical' if self.sign > 0 else 'paper'
        self.pairing = config.safety_pairing if pairing is None else pairing
        if self.pairing not in SAFETY_PAIRINGS:
            raise ValueError(f'pairing = {self.pairing!r}: expected one of {list(SAFETY_PAIRINGS)}')
        if constants is None:
            constants = workspace_constants(config, resolution=resolution,
                                            elastic_sign=self.elastic_sign)
        self.constants = constants
        self.t_min_max, self.sigma_min_max = _coerce_constants(constants)
        self.slack_threshold = float(slack_threshold)
        self.tan_cap = float(tan_cap)
        self.tension_tolerance = float(tension_tolerance)
        # Plain-float copies for the scalar fast path.
        self._pulleys = scalar_pulleys(config)
        self._cx, self._cy = (float(v) for v in config.workspace_center_xy)
        self._zm = float(config.upper_surface_z)
        self._ea = float(config.cable_ea)
        g = config.elastic
        self._ke, self._le0 = (0.0, 0.0) if g is None else (float(g.stiffness), float(g.free_length))
        w = config.weights
        self._w = (w.eta_TP, w.eta_KP, w.eta_T, w.eta_K, w.eta_Pv, w.eta_Ph)

    # ------------------------------------------------------------------ API
    def evaluate(self, P, tensions, speed) -> SafetyEvaluation:
        """Index from measured tensions at pose(s) P with speed(s) |dP/dt| (m/s)."""
        P = np.asarray(P, dtype=float)
        T = np.asarray(tensions, dtype=float)
        if P.shape == (3,) and T.shape == (4,) and np.ndim(speed) == 0:
            return self.evaluate_scalar(P, T, speed)
        shape = np.broadcast_shapes(P.shape[:-1], T.shape[:-1], np.shape(speed))
        P = np.broadcast_to(P, shape + (3,))
        t_e = elastic_forces(self.config, P)
        return self._evaluate_arrays(P, np.broadcast_to(T, shape + (4,)), t_e,
                                     np.broadcast_to(np.asarray(speed, dtype=float), shape), None)

    def evaluate_pose(self, P, speed=0.0, external_force=None) -> SafetyEvaluation:
        """Index with tensions from the min-variance distribution (offline analysis)."""
        F = self.config.analysis_external_force if external_force is None else external_force
        P = np.asarray(P, dtype=float)
        F = np.asarray(F, dtype=float)
        if P.shape == (3,) and F.shape == (3,) and np.ndim(speed) == 0:
            dist = distribute_tensions(self.config, P, F, elastic_sign=self.elastic_sign)
            return self.evaluate_scalar(P, dist.tensions, speed, dist.elastic, bool(dist.feasible))
        shape = np.broadcast_shapes(P.shape[:-1], F.shape[:-1], np.shape(speed))
        P = np.broadcast_to(P, shape + (3,))
        good = np.all(np.isfinite(P), axis=-1)
        with np.errstate(invalid='ignore'):
            dist = distribute_tensions(self.config, np.where(good[..., None], P, 0.5), F,
                                       elastic_sign=self.elastic_sign)
        T = np.where(good[..., None], dist.tensions, np.nan)
        return self._evaluate_arrays(P, T, dist.elastic, np.broadcast_to(np.asarray(speed, dtype=float), shape),
                                     dist.feasible | ~good)

    # ------------------------------------------------------------ vectorised
    def _tan(self, dz, h):
        """tan theta = dz / h with h floored so that |tan| <= tan_cap."""
        with np.errstate(divide='ignore', invalid='ignore'):
            return dz / np.maximum(h, np.abs(dz) / self.tan_cap)

    def _evaluate_arrays(self, P, T, t_e, speed, feasible) -> SafetyEvaluation:
        cfg = self.config
        finite = (np.all(np.isfinite(P), axis=-1) & np.all(np.isfinite(T), axis=-1)
                  & np.isfinite(speed) & np.all(np.isfinite(t_e), axis=-1))
        with np.errstate(invalid='ignore', divide='ignore', over='ignore'):
            Ps = np.where(finite[..., None], P, 0.5)          # keep bad rows from warning
            Ts = np.where(finite[..., None], T, 1.0)
            _, _, geom_ok = cable_geometry(cfg.pulleys, Ps)
            t_min_p = np.min(T, axis=-1)
            t_max_p = np.max(T, axis=-1)
            weakest = np.argmin(Ts, axis=-1)
            K = stiffness_matrix(cfg, Ps, Ts, np.where(finite[..., None], t_e, 0.0),
                                 elastic_sign=self.elastic_sign)
            sv = stiffness_singular_values(K)
            sigma_max, sigma_min = sv[..., 0], sv[..., 2]
            # undefined (NaN) when every tension is 0, as on the scalar path
            phi_TP = np.where(t_max_p != 0, t_min_p / np.where(t_max_p != 0, t_max_p, 1.0), np.nan)
            phi_T = t_min_p / self.t_min_max
            phi_KP = sigma_min / sigma_max
            phi_K = sigma_min / self.sigma_min_max
            b = cfg.pulleys[weakest]                          # (..., 3) b*
            dz_p = b[..., 2] - P[..., 2]
            h_p = np.hypot(P[..., 0] - b[..., 0], P[..., 1] - b[..., 1])
            h_q = np.hypot(self._cx - b[..., 0], self._cy - b[..., 1])
            tan_p = self._tan(dz_p, h_p)
            tan_q = self._tan(dz_p, h_q)
            tan_m = self._tan(b[..., 2] - self._zm, h_q)
            phi_Ph = tan_p / tan_q
            phi_Pv = tan_m / tan_q
            e_tp, e_kp, e_t, e_k, e_pv, e_ph = self._w
            height = phi_Pv if self.pairing == 'bm' else phi_Ph
            s_struc = (e_tp * phi_TP + e_kp * phi_KP) * (e_t * phi_T + e_k * phi_K) \
                * (e_pv * height + e_ph * phi_Ph)
            v = np.abs(speed)
            f_v = np.clip(1.0 - v / cfg.v_max, 0.0, 1.0)
            degenerate = ~geom_ok | ~(tan_p > 0) | ~(tan_q > 0) | ~(tan_m >= 0) \
                | ~np.all(np.isfinite(sv), axis=-1) | ~(sigma_min > 0)
            infeasible = np.zeros(finite.shape, bool) if feasible is None else ~np.asarray(feasible)
            slack = ~(t_min_p >= self.slack_threshold) | ~(t_min_p > 0)
            over = t_max_p > cfg.tension_max + self.tension_tolerance
            code = np.select([~finite, infeasible, degenerate, slack, over, v >= cfg.v_max],
                             [NON_FINITE, INFEASIBLE, DEGENERATE, SLACK, OVER_TENSION, OVER_SPEED], OK)
            structural = (code != OK) & (code != OVER_SPEED)
            s_struc = np.where(structural, 0.0, np.maximum(s_struc, 0.0))
            index = np.where(code == OK, np.clip(s_struc * f_v, 0.0, 1.0), 0.0)
        nanf = lambda a: np.where(finite, a, np.nan)  # noqa: E731
        out = dict(index=index, s_struc=s_struc, f_v=f_v,
                   phi_TP=nanf(phi_TP), phi_T=nanf(phi_T), phi_KP=nanf(phi_KP), phi_K=nanf(phi_K),
                   phi_Pv=nanf(phi_Pv), phi_Ph=nanf(phi_Ph), t_min_p=nanf(t_min_p), t_max_p=nanf(t_max_p),
                   sigma_min=nanf(sigma_min), sigma_max=nanf(sigma_max),
                   reason=_REASON_ARRAY[code], reason_code=code.astype(np.int8),
                   weakest_cable=np.where(finite, weakest, -1),
                   feasible=finite & ~infeasible)
        if np.ndim(index) == 0:
            out = {k: np.asarray(v).item() for k, v in out.items()}
        else:
            out = {k: np.asarray(v) for k, v in out.items()}
        return SafetyEvaluation(**out)

    # ------------------------------------------------------------ scalar path
    def evaluate_scalar(self, P, tensions, speed, elastic=None, feasible=True) -> SafetyEvaluation:
        """One pose in plain Python floats (the supervisor's hot path).

        elastic: t_e (4,) or None (computed at P); feasible=False marks the
        pose infeasible (evaluate_pose). Same definitions as the vectorised
        path (tested to agree); the 3x3 eigenvalues use the closed-form
        trigonometric solution.
        """
        nan = math.nan
        x, y, z = (float(v) for v in P)
        T = [float(v) for v in tensions]
        v = abs(float(speed))
        e_tp, e_kp, e_t, e_k, e_pv, e_ph = self._w
        cfg = self.config
        isfin = math.isfinite
        te_given = None if elastic is None else [float(t) for t in elastic]
        if not (isfin(x) and isfin(y) and isfin(z) and isfin(v) and all(isfin(t) for t in T)
                and (te_given is None or all(isfin(t) for t in te_given))):
            return SafetyEvaluation(0.0, 0.0, nan if not isfin(v) else max(0.0, min(1.0, 1.0 - v / cfg.v_max)),
                                    nan, nan, nan, nan, nan, nan, nan, nan, nan, nan,
                                    'non_finite', NON_FINITE, -1, False)
        geom_ok, sigma_max, sigma_min = self._scalar_stiffness(x, y, z, T, te_given)
        t_min_p = min(T)
        t_max_p = max(T)
        weakest = T.index(t_min_p)
        phi_TP = t_min_p / t_max_p if t_max_p != 0 else nan
        phi_T = t_min_p / self.t_min_max
        phi_KP = sigma_min / sigma_max if sigma_max > 0 else nan
        phi_K = sigma_min / self.sigma_min_max
        ok_pos, phi_Pv, phi_Ph = self._scalar_position(x, y, z, weakest)
        height = phi_Pv if self.pairing == 'bm' else phi_Ph
        s_struc = (e_tp * phi_TP + e_kp * phi_KP) * (e_t * phi_T + e_k * phi_K) * (e_pv * height + e_ph * phi_Ph)
        f_v = max(0.0, min(1.0, 1.0 - v / cfg.v_max))
        code = self._scalar_reason(feasible, geom_ok and ok_pos and isfin(sigma_min) and sigma_min > 0,
                                   t_min_p, t_max_p, v)
        if code not in (OK, OVER_SPEED):
            s_struc = 0.0
        elif not s_struc > 0:
            s_struc = 0.0
        index = max(0.0, min(1.0, s_struc * f_v)) if code == OK else 0.0
        return SafetyEvaluation(index, s_struc, f_v, phi_TP, phi_T, phi_KP, phi_K, phi_Pv, phi_Ph,
                                t_min_p, t_max_p, sigma_min, sigma_max, REASONS[code], code, weakest,
                                bool(feasible))

    def _scalar_stiffness(self, x, y, z, T, te_given) -> tuple[bool, float, float]:
        """(geom_ok, sigma_Pmax, sigma_Pmin) of the stiffness K at P under tensions T.

        K = sum_i a_i u_i u_i^T + (sum_i g_i) I with g_i = (T_i + s t_ei) / L_i and
        a_i = EA / L_i + k_e - g_i; geom_ok is False if P sits on a pulley.
        """
        s = self.sign
        k00 = k01 = k02 = k11 = k12 = k22 = 0.0
        g_sum = 0.0
        cables, geom_ok = scalar_cable_directions(self._pulleys, x, y, z)
        for i, ((ux, uy, uz, L), Ti) in enumerate(zip(cables, T)):
            te = self._ke * (L - self._le0) if te_given is None else te_given[i]
            g = (Ti + s * te) / L
            a = self._ea / L + self._ke - g          # springs add stiffness under both signs
            g_sum += g
            k00 += a * ux * ux
            k01 += a * ux * uy
            k02 += a * ux * uz
            k11 += a * uy * uy
            k12 += a * uy * uz
            k22 += a * uz * uz
        k00 += g_sum
        k11 += g_sum
        k22 += g_sum
        ev = _sym3_eigenvalues(k00, k01, k02, k11, k12, k22)
        sv = sorted((abs(e) for e in ev), reverse=True)
        return geom_ok, sv[0], sv[2]

    def _scalar_position(self, x, y, z, weakest) -> tuple[bool, float, float]:
        """(ok_pos, phi_Pv, phi_Ph) from the angles to b*, the pulley of the weakest cable.

        ok_pos: P and Q below b* and M not above it (else the pose is degenerate).
        """
        nan = math.nan
        bx, by, bz = self._pulleys[weakest]
        cap = self.tan_cap
        dz_p = bz - z
        h_p = math.hypot(x - bx, y - by)
        h_q = math.hypot(self._cx - bx, self._cy - by)
        tan_p = _capped_tan(dz_p, h_p, cap)
        tan_q = _capped_tan(dz_p, h_q, cap)
        tan_m = _capped_tan(bz - self._zm, h_q, cap)
        ok_pos = tan_p > 0 and tan_q > 0 and tan_m >= 0
        phi_Ph = tan_p / tan_q if tan_q != 0 and math.isfinite(tan_q) else nan
        phi_Pv = tan_m / tan_q if tan_q != 0 and math.isfinite(tan_q) else nan
        return ok_pos, phi_Pv, phi_Ph

    def _scalar_reason(self, feasible, regular, t_min_p, t_max_p, v) -> int:
        """The reason code of a finite pose, first match in the module docstring's order.

        regular: the geometry, the angles and sigma_Pmin allow an index (else 'degenerate').
        """
        if not feasible:
            return INFEASIBLE
        if not regular:
            return DEGENERATE
        if not (t_min_p >= self.slack_threshold and t_min_p > 0):
            return SLACK
        if t_max_p > self.config.tension_max + self.tension_tolerance:
            return OVER_TENSION
        if v >= self.config.v_max:
            return OVER_SPEED
        return OK


def scalar_pulleys(config: RobotConfig) -> list[tuple[float, float, float]]:
    """The pulleys b_i of a robot file as plain-float tuples (the scalar hot path's form)."""
    return [tuple(float(v) for v in b) for b in config.pulleys]


def scalar_cable_directions(pulleys, x: float, y: float, z: float) -> tuple[list, bool]:
    """([(ux, uy, uz, L)] per cable, geom_ok) at P = (x, y, z), in plain floats.

    u_i the unit vector from P toward pulley b_i, L_i = |b_i - P|; geom_ok is False if P sits
    on a pulley (L_i floored at 1e-9 there). The scalar path's cable geometry: the stiffness of
    evaluate_scalar and the supervisor's limb rule (cdlr_safety.supervision.LimbRule) share it.
    """
    geom_ok = True
    out = []
    for bx, by, bz in pulleys:
        dx, dy, dz = bx - x, by - y, bz - z
        L = math.sqrt(dx * dx + dy * dy + dz * dz)
        if not L > _LENGTH_EPS:
            geom_ok = False
            L = _LENGTH_EPS
        out.append((dx / L, dy / L, dz / L, L))
    return out, geom_ok


def _capped_tan(dz, h, cap):
    """tan theta = dz / h with h floored so that |tan| <= cap (NaN if h and dz are 0)."""
    h = max(h, abs(dz) / cap)
    return dz / h if h > 0 else math.nan


def _sym3_eigenvalues(a00, a01, a02, a11, a12, a22) -> tuple[float, float, float]:
    """Eigenvalues of a symmetric 3x3 matrix, closed form (Smith 1961), descending."""
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1
    if p2 <= 1e-300:
        return q, q, q
    p = math.sqrt(p2 / 6.0)
    det_b = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
             + a02 * (a01 * a12 - b11 * a02))
    r = max(-1.0, min(1.0, det_b / (2.0 * p ** 3)))
    phi = math.acos(r) / 3.0
    e1 = q + 2.0 * p * math.cos(phi)
    e3 = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    return e1, 3.0 * q - e1 - e3, e3
