"""Design optimisation of the CDLR frame: where to put the four pulleys for a task.

Design variables (FrameSpace): the four pulley heights z_i within the screw
sliders' range and, optionally, the pulleys' x/y anchor positions within
+-(dx, dy) of the base configuration's, inside the frame's footprint. A design
is a vector X; FrameSpace.pulleys(X) gives the (..., 4, 3) pulley positions.

Task (Task): points of P to train over, from an E1 or E2 reference path of
cdlr_model.trajectories for a patient (hip position, segment lengths), a
waypoint CSV (t, x, y, z) or a box region; each with the path speed (S_index
= S_struc f(v) along a path; 0 for regions).

FrameEvaluator computes, for a batch of designs x task poses at once, the
quantities of the safety library (safety.md, model.md) with an independent
implementation vectorised over the designs too (the library takes one
configuration at a time; the tests check this one against
cdlr_safety.index.SafetyEvaluator pose by pose):

* minimum-variance tensions within [T_min, T_max] (closed form on the null
  space, from one SVD of A = [u_1 .. u_4]), the feasibility flag;
* stiffness K = sum (k_i + k_e) u u^T + sum (tau_i / L_i)(I - u u^T) and its
  singular values;
* the position, tension and stiffness factors and S_struc (BM pairing by
  default), 0 where the library reports a structural reason (infeasible,
  degenerate, slack, over-tension);
* the condition number of the cable Jacobian J (rows -u_i^T).

The normalisation constants T^min_max and sigma^min_max of phi_T and phi_K
are, by default ('fixed'), those of the base configuration (the library's
workspace scan): a common yardstick, so that a design is not rewarded for
lowering its own workspace maximum. 'own' recomputes them for every design
on a coarse scan of the same box (documented resolution, vectorised).

Objectives (minimised; `objective_names`): 's_min' = -min S_struc along the
task, 's_mean' = -mean S_struc, 'feasible' = -(share of the task with every
tension in [T_min, T_max]), 'cond' = mean condition number of J; each plus
penalty x (1 - feasible share) (constraint as a penalty; 0 for 'feasible').

The cuff on a limb (LimbLoad, issue 18 part 5): the objectives above treat P as
a free 3-DOF point under a constant force. With a limb hinged at a hip, P has 2
DOF, the cables supply only the wrench perpendicular to the limb and the four
tensions have a 2-D null space (cdlr_model.limb_statics). Two objectives:

* 'limb_s_min' = -(min over the task of S_struc of the controller's limb plan)
  + penalty x (share of the task where the plan misses the floor). The plan is
  limb_statics.distribute_limb_tensions (the least pretension keeping every
  cable at the limb's floor, the controller's limb_floor 25 N by default),
  called once on designs x poses; S_struc of its tensions is the same
  computation as for the min-variance tensions (evaluate_tensions, as
  SafetyEvaluator.evaluate on measured tensions), with the evaluator's
  constants: what the supervisor, not told about the limb, computes.
* 'limb_floor' (headroom only) = -(min over the task of the highest floor t*
  every cable can be kept at, with tensions <= T_max, for the limb's wrench at
  each point) + penalty x (share of the task where t* is below the floor, or no
  tensions hold the pose). t* is computed here independently (an SVD of the
  2 x 4 perpendicular statics, the LP max t s.t. t <= T <= T_max by Cramer's
  rule on its 28 candidate vertices), vectorised over designs x poses.

The tests check both against limb_statics and SafetyEvaluator pose by pose.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cdlr_model.config import RobotConfig
from cdlr_model.statics import resolve_elastic_sign

OBJECTIVES = ('s_min', 's_mean', 'feasible', 'cond', 'limb_s_min', 'limb_floor')
LIMB_OBJECTIVES = ('limb_s_min', 'limb_floor')      # need FrameEvaluator(limb=...)
# limb_s_min: per unit share of the task where the limb plan misses the floor, as s_min's [chosen];
# limb_floor: N per unit share of the task below the floor (1 N per 1 %) [chosen]
DEFAULT_PENALTY = {'s_min': 1.0, 's_mean': 1.0, 'feasible': 0.0, 'cond': 10.0, 'limb_s_min': 1.0,
                   'limb_floor': 100.0}
LIMB_FLOOR = 25.0              # N, the controller's default limb_floor (docs/safety.md)
TAN_CAP = 1e3                  # as cdlr_safety.index.TAN_THETA_CAP
SLACK_THRESHOLD = 1.0          # N, as cdlr_safety.index.DEFAULT_SLACK_THRESHOLD
TENSION_TOLERANCE = 1e-6       # N, as SafetyEvaluator's default
OWN_CONSTANTS_RESOLUTION = 0.05   # m, scan of the 'own' constants
_RANK_EPS = 1e-10
_FEAS_TOL = 1e-9


# ------------------------------------------------------------------ design space
@dataclass(frozen=True)
class FrameSpace:
    """Box of the design variables around a base configuration."""
    base: RobotConfig
    z_range: tuple = (0.76, 0.80)      # slider range of every pulley height (m) [chosen]
    move_xy: bool = False
    dx: float = 0.1                    # +- x travel of a pulley anchor (m) [chosen]
    dy: float = 0.4                    # +- y travel (m) [chosen]
    frame_x: tuple | None = None       # footprint of the frame; default the workspace x/y box
    frame_y: tuple | None = None

    def __post_init__(self):
        lo, hi = self.z_range
        if not lo < hi:
            raise ValueError(f'z_range = {self.z_range}: expected low < high')
        top = max(self.base.workspace_z[1], self.base.scan_z[1], self.base.upper_surface_z)
        if lo <= top:
            raise ValueError(f'z_range low {lo} m must lie above the workspace box / constants scan / upper '
                             f'surface (z <= {top} m) of the configuration: pulleys must stay above them')

    @property
    def names(self) -> list[str]:
        n = [f'z{i + 1}' for i in range(4)]
        if self.move_xy:
            n += [f'{c}{i + 1}' for i in range(4) for c in ('x', 'y')]
        return n

    @property
    def dim(self) -> int:
        return len(self.names)

    @property
    def bounds(self) -> np.ndarray:
        fx = self.frame_x or self.base.workspace_x
        fy = self.frame_y or self.base.workspace_y
        b = [tuple(self.z_range)] * 4
        if self.move_xy:
            for x0, y0, _ in self.base.pulleys:
                b.append((max(fx[0], x0 - self.dx), min(fx[1], x0 + self.dx)))
                b.append((max(fy[0], y0 - self.dy), min(fy[1], y0 + self.dy)))
        return np.array(b, dtype=float)

    def vector(self, pulleys=None) -> np.ndarray:
        """Design vector of a pulley set (default: the base configuration's, heights clipped to the range)."""
        p = self.base.pulleys if pulleys is None else np.asarray(pulleys, dtype=float)
        x = list(np.clip(p[:, 2], *self.z_range))
        if self.move_xy:
            for xi, yi, _ in p:
                x += [xi, yi]
        return np.array(x, dtype=float)

    def pulleys(self, X) -> np.ndarray:
        """(..., 4, 3) pulley positions of designs X (..., dim)."""
        X = np.asarray(X, dtype=float)
        out = np.broadcast_to(self.base.pulleys, X.shape[:-1] + (4, 3)).copy()
        out[..., 2] = X[..., :4]
        if self.move_xy:
            xy = X[..., 4:12].reshape(X.shape[:-1] + (4, 2))
            out[..., :2] = xy
        return out

    def config(self, X) -> RobotConfig:
        """The base configuration with the pulleys of design X (validated)."""
        return self.base.with_changes(pulleys=self.pulleys(np.asarray(X, dtype=float)).tolist())


# ------------------------------------------------------------------------ task
@dataclass
class Task:
    name: str
    points: np.ndarray          # (m, 3)
    speeds: np.ndarray          # (m,) |dP/dt| along the path (0 for a region)
    times: np.ndarray | None = None
    params: dict = field(default_factory=dict)
    velocities: np.ndarray | None = None      # (m, 3) dP/dt along a path (None for a region)
    accelerations: np.ndarray | None = None   # (m, 3) d2P/dt2 along a path


@dataclass(frozen=True)
class LimbLoad:
    """The cuff at the end of a limb hinged at a hip: what the cables must supply at each task point."""
    hip: np.ndarray             # (3,) m
    length: float               # m, hip to cuff
    wrench: np.ndarray          # (m, 3) N: w = -(every non-cable force on P) at each task point
    floor: float = LIMB_FLOOR   # N, the tension every cable should keep (the controller's limb_floor)
    params: dict = field(default_factory=dict)


def e1_task(samples: int = 147, hip=(0.25, 0.84, 1.2), l_thigh=0.42327, l_calf=0.39681,
            theta_max_deg=30.0, t_reverse=7.3) -> Task:
    """E1 flexion-extension of a patient: hip at `hip` (m), straight leg of thigh + calf."""
    from cdlr_model.trajectories import E1FlexionExtension
    tr = E1FlexionExtension(x0=hip[0], y0=hip[1], z0=hip[2], l_thigh=l_thigh, l_calf=l_calf,
                            theta_max_deg=theta_max_deg, t_reverse=t_reverse)
    return _path_task('e1', tr, samples, dict(hip=list(hip), l_thigh=l_thigh, l_calf=l_calf,
                                              theta_max_deg=theta_max_deg, t_reverse=t_reverse))


def e2_task(samples: int = 200, centre=(0.25, 0.84, 0.5), R1=0.05, R2=0.1) -> Task:
    """E2 line + circles at height centre[2] around (centre[0], centre[1])."""
    from cdlr_model.trajectories import E2LineCircles
    tr = E2LineCircles(x0=centre[0], y0=centre[1], z0=centre[2], R1=R1, R2=R2)
    return _path_task('e2', tr, samples, dict(centre=list(centre), R1=R1, R2=R2))


def waypoint_task(path: str, samples: int = 200) -> Task:
    from cdlr_model.trajectories import WaypointTrajectory
    tr = WaypointTrajectory.from_csv(path)
    return _path_task('waypoints', tr, samples, dict(path=str(path)))


def region_task(box, resolution: float = 0.05) -> Task:
    """Grid points of a box ((x0, x1), (y0, y1), (z0, z1)), both ends included."""
    axes = []
    for lo, hi in box:
        if not lo <= hi:
            raise ValueError(f'region {box}: expected low <= high on every axis')
        n = max(1, int(math.ceil((hi - lo) / resolution - 1e-9))) if hi > lo else 0
        axes.append(np.linspace(lo, hi, n + 1))
    P = np.stack(np.meshgrid(*axes, indexing='ij'), -1).reshape(-1, 3)
    return Task('region', P, np.zeros(len(P)), None, dict(box=[list(b) for b in box], resolution=resolution))


def _path_task(name, traj, samples, params) -> Task:
    if int(samples) < 2:
        raise ValueError(f'samples = {samples}: need at least 2')
    t = np.linspace(0.0, traj.duration, int(samples), endpoint=False)
    pos, vel, acc = traj.sample(t)
    return Task(name, pos, np.linalg.norm(vel, axis=-1), t, dict(params, duration=traj.duration), vel, acc)


# ------------------------------------------------------------------ evaluator
@dataclass
class FrameValues:
    """Arrays over (designs, poses)."""
    s_struc: np.ndarray
    feasible: np.ndarray
    t_min: np.ndarray
    t_max: np.ndarray
    sigma_min: np.ndarray
    sigma_max: np.ndarray
    cond: np.ndarray
    tensions: np.ndarray
    phi: dict


def _svd_statics(u, w, t_min, t_max):
    """Min-variance tensions of A T = w (A = u^T), bounded; via one SVD of A."""
    A = np.swapaxes(u, -1, -2)                                  # (..., 3, 4)
    U, s, Vt = np.linalg.svd(A, full_matrices=True)            # Vt (..., 4, 4)
    ok = s[..., 2] > _RANK_EPS * np.maximum(s[..., 0], 1e-300)
    with np.errstate(divide='ignore', invalid='ignore'):
        y = np.einsum('...ji,...j->...i', U, w) / s            # S^-1 U^T w
    T0 = np.einsum('...ji,...j->...i', Vt[..., :3, :], y)      # V_r y = A^+ w
    n = Vt[..., 3, :]
    c = T0 - T0.mean(-1, keepdims=True)
    d = n - n.mean(-1, keepdims=True)
    dd = np.sum(d * d, -1)
    with np.errstate(divide='ignore', invalid='ignore'):
        lam_star = np.where(dd > 1e-15, -np.sum(c * d, -1) / dd, 0.0)
        pos, neg = n > 1e-12, n < -1e-12
        a = (t_min - T0) / n
        b = (t_max - T0) / n
        flat_ok = (T0 >= t_min - _FEAS_TOL) & (T0 <= t_max + _FEAS_TOL)
        lo = np.max(np.where(pos, a, np.where(neg, b, np.where(flat_ok, -np.inf, np.inf))), -1)
        hi = np.min(np.where(pos, b, np.where(neg, a, np.where(flat_ok, np.inf, -np.inf))), -1)
    feasible = (lo <= hi + _FEAS_TOL) & ok
    lam = np.where(feasible, np.clip(lam_star, lo, np.maximum(lo, hi)), lam_star)
    T = T0 + lam[..., None] * n
    cond = np.where(ok, s[..., 0] / np.where(ok, s[..., 2], 1.0), np.inf)
    return np.where(ok[..., None], T, np.nan), feasible & np.isfinite(lam), cond, ok


# candidate vertices of the max-min LP in (z1, z2, t): three active bounds of different cables,
# at least one of them a floor (without one t is free): (cable, is_upper) triples
_LIMB_TRIPLES = [tuple(zip(c, kind)) for c in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3))
                 for kind in ((0, 0, 0), (0, 0, 1), (0, 1, 0), (1, 0, 0), (0, 1, 1), (1, 0, 1), (1, 1, 0))]
_LIMB_TOL = 1e-7               # N, bound checks of the candidates (as limb_statics)


def _limb_highest_floor(u, e, w, t_max):
    """max t s.t. t <= T_i <= t_max and (I - e e^T)(A T - w) = 0, A = [u_1 .. u_4] (...).

    NaN where the perpendicular statics has rank < 2 or the input is not finite; -inf where no
    tensions <= t_max hold the pose.
    """
    # orthonormal basis p1, p2 of the plane perpendicular to e
    helper = np.where((np.abs(e[..., 0]) < 0.9)[..., None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    p1 = helper - np.sum(helper * e, -1)[..., None] * e
    with np.errstate(divide='ignore', invalid='ignore'):
        p1 = p1 / np.sqrt(np.sum(p1 * p1, -1))[..., None]
    p2 = np.cross(e, p1)
    pb = np.stack([p1, p2], -2)                                   # (..., 2, 3)
    M = np.einsum('...kj,...ij->...ki', pb, u)                    # (..., 2, 4): p_k . u_i
    b = np.einsum('...kj,...j->...k', pb, w)
    good = np.all(np.isfinite(M), (-2, -1)) & np.all(np.isfinite(b), -1)
    M = np.where(good[..., None, None], M, 0.0)
    b = np.where(good[..., None], b, 0.0)
    U, s, Vt = np.linalg.svd(M, full_matrices=True)               # Vt (..., 4, 4)
    ok = good & (s[..., 1] > _RANK_EPS * np.maximum(s[..., 0], 1e-300))
    with np.errstate(divide='ignore', invalid='ignore'):
        y = np.einsum('...ji,...j->...i', U, b) / s
    T0 = np.einsum('...ji,...j->...i', Vt[..., :2, :], y)         # M^+ b
    N = np.swapaxes(Vt[..., 2:, :], -1, -2)                       # (..., 4, 2) orthonormal null space
    T0 = np.where(ok[..., None], T0, 0.0)
    # rows r . (z1, z2, t) = h: a floor of cable i: N_i z - t = -T0_i; a bound: N_i z = t_max - T0_i
    cab = np.array([[c for c, _ in tr] for tr in _LIMB_TRIPLES])          # (28, 3)
    upper = np.array([[k for _, k in tr] for tr in _LIMB_TRIPLES], bool)  # (28, 3)
    Nc = N[..., cab, :]                                                   # (..., 28, 3, 2)
    R = np.concatenate([Nc, np.broadcast_to(np.where(upper, 0.0, -1.0)[..., None], Nc.shape[:-1] + (1,))], -1)
    h = np.where(upper, t_max - T0[..., cab], -T0[..., cab])              # (..., 28, 3)
    a, bb, c = R[..., 0, :], R[..., 1, :], R[..., 2, :]
    bxc = np.cross(bb, c)
    det = np.sum(a * bxc, -1)
    # Cramer: x = (h0 (b x c) + h1 (c x a) + h2 (a x b)) / det
    with np.errstate(divide='ignore', invalid='ignore'):
        x = (h[..., 0, None] * bxc + h[..., 1, None] * np.cross(c, a) + h[..., 2, None] * np.cross(a, bb)) \
            / det[..., None]
    T = T0[..., None, :] + np.einsum('...ij,...vj->...vi', N, x[..., :2])  # (..., 28, 4)
    t = x[..., 2]
    inside = np.all((T >= t[..., None] - _LIMB_TOL) & (T <= t_max + _LIMB_TOL), -1)
    cand = np.where((np.abs(det) > 1e-12) & inside & np.isfinite(t), t, -np.inf)
    return np.where(ok, np.max(cand, -1), np.nan)


class FrameEvaluator:
    """Safety quantities of many frame designs over task poses (see module doc)."""

    def __init__(self, base: RobotConfig, points, speeds=None, *, elastic_sign: str | None = None,
                 constants='fixed', own_resolution: float = OWN_CONSTANTS_RESOLUTION, external_force=None,
                 pairing: str | None = None, limb: LimbLoad | None = None):
        self.base = base
        self.points = np.asarray(points, dtype=float).reshape(-1, 3)
        self.limb = limb
        if limb is not None:
            if np.shape(limb.wrench) != self.points.shape:
                raise ValueError(f'limb.wrench has shape {np.shape(limb.wrench)}: expected one force per task '
                                 f'point {self.points.shape}')
            if base.elastic is not None:
                raise ValueError(f'elastic group {base.elastic_group_name!r} with a limb: the limb statics '
                                 '(cdlr_model.limb_statics, the controller\'s limb plan) has no elastic elements; '
                                 "use elastic group 'none'")
            if not (0.0 < limb.floor <= base.tension_max):
                raise ValueError(f'limb floor = {limb.floor} N: expected 0 < floor <= T_max ({base.tension_max} N)')
        self.speeds = np.zeros(len(self.points)) if speeds is None else np.asarray(speeds, float).reshape(-1)
        self.sign = resolve_elastic_sign(base, elastic_sign)
        self.elastic_sign = 'physical' if self.sign > 0 else 'paper'
        self.force = np.asarray(base.analysis_external_force if external_force is None else external_force, float)
        self.pairing = base.safety_pairing if pairing is None else pairing
        self.own_resolution = float(own_resolution)
        if isinstance(constants, str):
            if constants not in ('fixed', 'own'):
                raise ValueError(f"constants = {constants!r}: expected 'fixed', 'own' or (T^min_max, sigma^min_max)")
            self.constants_mode = constants
            if constants == 'fixed':
                from cdlr_safety.workspace import workspace_constants
                c = workspace_constants(base, elastic_sign=self.elastic_sign, external_force=self.force)
                self.constants = (c.t_min_max, c.sigma_min_max)
            else:
                self.constants = None
        else:
            self.constants_mode = 'given'
            self.constants = (float(constants[0]), float(constants[1]))
        if self.constants_mode == 'own':
            from cdlr_safety.workspace import grid_axis, scan_box
            axes = [grid_axis(lo, hi, self.own_resolution) for lo, hi in scan_box(base)]
            self.scan_points = np.stack(np.meshgrid(*axes, indexing='ij'), -1).reshape(-1, 3)

    # -------------------------------------------------------------- core batch
    def _geometry(self, pulleys, P):
        """u (n, m, 4, 3) unit vectors P -> pulleys, L (n, m, 4), the elastic forces t_e (n, m, 4)."""
        vec = pulleys[:, None, :, :] - P[None, :, None, :]            # (n, m, 4, 3)
        L = np.sqrt(np.sum(vec * vec, -1))
        with np.errstate(divide='ignore', invalid='ignore'):
            u = vec / L[..., None]
        g = self.base.elastic
        t_e = np.zeros(L.shape) if g is None else g.stiffness * (L - g.free_length)
        return u, L, t_e

    def _statics(self, pulleys, P):
        """u, L, t_e, tensions, feasible, cond, ok for pulleys (n, 4, 3) x P (m, 3)."""
        cfg = self.base
        u, L, t_e = self._geometry(pulleys, P)
        w = -self.force - self.sign * np.einsum('...ij,...i->...j', u, t_e)
        T, feasible, cond, ok = _svd_statics(u, w, cfg.tension_min, cfg.tension_max)
        ok = ok & np.all(L > 1e-9, -1)
        return u, L, t_e, T, feasible & ok, cond, ok

    def _stiffness_sv(self, u, L, T, t_e):
        cfg = self.base
        ke = 0.0 if cfg.elastic is None else cfg.elastic.stiffness
        with np.errstate(divide='ignore', invalid='ignore'):
            k = cfg.cable_ea / L + ke
            g = (T + self.sign * t_e) / L
        K = np.einsum('...i,...ij,...ik->...jk', k - g, u, u) + np.sum(g, -1)[..., None, None] * np.eye(3)
        good = np.all(np.isfinite(K), axis=(-2, -1))
        ev = np.linalg.eigvalsh(np.where(good[..., None, None], K, np.eye(3)))
        sv = -np.sort(-np.abs(ev), -1)
        return np.where(good[..., None], sv, np.nan)

    def own_constants(self, pulleys) -> np.ndarray:
        """(n, 2) T^min_max, sigma^min_max of each design on the coarse scan (see module doc)."""
        pulleys = np.asarray(pulleys, float).reshape(-1, 4, 3)
        u, L, t_e, T, feas, _, ok = self._statics(pulleys, self.scan_points)
        sv = self._stiffness_sv(u, L, T, t_e)
        tmin = np.min(T, -1)
        smin = sv[..., 2]
        fin = np.isfinite(tmin) & np.isfinite(smin)
        f2 = feas & fin
        t_feas = np.max(np.where(f2, tmin, -np.inf), -1)
        t_all = np.max(np.where(fin, tmin, -np.inf), -1)
        t = np.where(np.any(f2, -1), t_feas, t_all)
        s = np.max(np.where(fin, smin, -np.inf), -1)
        return np.stack([t, s], -1)

    def evaluate(self, pulleys, points=None) -> FrameValues:
        """All quantities for pulleys (n, 4, 3) at the task points (or `points`)."""
        pulleys = np.asarray(pulleys, float).reshape(-1, 4, 3)
        P = self.points if points is None else np.asarray(points, float).reshape(-1, 3)
        u, L, t_e, T, feasible, cond, ok = self._statics(pulleys, P)
        return self._values(pulleys, P, u, L, t_e, T, feasible, cond, ok)

    def evaluate_tensions(self, pulleys, tensions, points=None) -> FrameValues:
        """The quantities of given tensions (n, m, 4) (e.g. the limb plan's) for pulleys (n, 4, 3) at the task points.

        As cdlr_safety.index.SafetyEvaluator.evaluate (measured tensions): no feasibility test
        (feasible = finite tensions and geometry), S_struc 0 where a tension is not finite, slack, over
        T_max or the pose is degenerate; cond is not computed (NaN).
        """
        pulleys = np.asarray(pulleys, float).reshape(-1, 4, 3)
        P = self.points if points is None else np.asarray(points, float).reshape(-1, 3)
        u, L, t_e = self._geometry(pulleys, P)
        T = np.broadcast_to(np.asarray(tensions, float), L.shape)
        ok = np.all(L > 1e-9, -1) & np.all(np.isfinite(T), -1) & np.all(np.isfinite(P), -1)[None]
        return self._values(pulleys, P, u, L, t_e, T, ok, np.full(ok.shape, np.nan), ok)

    def _values(self, pulleys, P, u, L, t_e, T, feasible, cond, ok) -> FrameValues:
        """The factors and S_struc of tensions T (n, m, 4) (see module doc); `ok` False: degenerate."""
        cfg = self.base
        sv = self._stiffness_sv(u, L, T, t_e)
        if self.constants_mode == 'own':
            c = self.own_constants(pulleys)
            tmm, smm = c[:, 0:1], c[:, 1:2]
        else:
            tmm, smm = self.constants
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            t_min, t_max = np.min(T, -1), np.max(T, -1)
            weakest = np.argmin(np.where(np.isfinite(T), T, np.inf), -1)
            sig_max, sig_min = sv[..., 0], sv[..., 2]
            phi_TP = t_min / t_max
            phi_T = t_min / tmm
            phi_KP = sig_min / sig_max
            phi_K = sig_min / smm
            b = np.take_along_axis(np.broadcast_to(pulleys[:, None], T.shape + (3,)),
                                   weakest[..., None, None], -2)[..., 0, :]          # (n, m, 3) b*
            cx, cy = cfg.workspace_center_xy
            dz = b[..., 2] - P[None, :, 2]
            h_p = np.hypot(P[None, :, 0] - b[..., 0], P[None, :, 1] - b[..., 1])
            h_q = np.hypot(cx - b[..., 0], cy - b[..., 1])
            tan = lambda dz_, h: dz_ / np.maximum(h, np.abs(dz_) / TAN_CAP)  # noqa: E731
            tan_p, tan_q, tan_m = tan(dz, h_p), tan(dz, h_q), tan(b[..., 2] - cfg.upper_surface_z, h_q)
            phi_Ph = tan_p / tan_q
            phi_Pv = tan_m / tan_q
            wt = cfg.weights
            height = phi_Pv if self.pairing == 'bm' else phi_Ph
            s = ((wt.eta_TP * phi_TP + wt.eta_KP * phi_KP) * (wt.eta_T * phi_T + wt.eta_K * phi_K)
                 * (wt.eta_Pv * height + wt.eta_Ph * phi_Ph))
            degenerate = ~ok | ~(tan_p > 0) | ~(tan_q > 0) | ~(tan_m >= 0) | ~np.all(np.isfinite(sv), -1) \
                | ~(sig_min > 0)
            slack = ~(t_min >= SLACK_THRESHOLD) | ~(t_min > 0)
            over = t_max > cfg.tension_max + TENSION_TOLERANCE
            bad = ~feasible | degenerate | slack | over
            s = np.where(bad, 0.0, np.maximum(s, 0.0))
        return FrameValues(s, feasible, t_min, t_max, sig_min, sig_max, cond, T,
                           dict(phi_TP=phi_TP, phi_T=phi_T, phi_KP=phi_KP, phi_K=phi_K, phi_Ph=phi_Ph,
                                phi_Pv=phi_Pv))

    def limb_highest_floor(self, pulleys, points=None, wrench=None) -> np.ndarray:
        """(n, m) the highest floor t* (N) each design allows at each task point with the limb (see module doc).

        NaN where the cables do not span the plane perpendicular to the limb; -inf where no tensions
        <= T_max hold the pose.
        """
        if self.limb is None:
            raise ValueError('no limb: construct the FrameEvaluator with limb=LimbLoad(...)')
        pulleys = np.asarray(pulleys, float).reshape(-1, 4, 3)
        P = self.points if points is None else np.asarray(points, float).reshape(-1, 3)
        w = self.limb.wrench if wrench is None else np.asarray(wrench, float).reshape(-1, 3)
        vec = pulleys[:, None, :, :] - P[None, :, None, :]            # (n, m, 4, 3)
        L = np.sqrt(np.sum(vec * vec, -1))
        with np.errstate(divide='ignore', invalid='ignore'):
            u = vec / L[..., None]
            d = self.limb.hip - P
            dn = np.sqrt(np.sum(d * d, -1))
            e = d / dn[:, None]
        ok = np.all(L > 1e-9, -1) & (dn > 1e-6)[None]
        e, w = np.broadcast_to(e, u.shape[:2] + (3,)), np.broadcast_to(w, u.shape[:2] + (3,))
        with np.errstate(invalid='ignore', over='ignore'):
            t = _limb_highest_floor(np.where(ok[..., None, None], u, np.nan), e, w, self.base.tension_max)
        return np.where(ok, t, np.nan)

    def limb_plan(self, pulleys, points=None, wrench=None):
        """The controller's limb plan for each design at each task point: cdlr_model.limb_statics'
        LimbTensions over (n, m), the least pretension keeping every cable at the limb's floor
        (t_min = min(floor, T_min), t_max = T_max, as FsmvaController with a limb)."""
        from cdlr_model.limb_statics import distribute_limb_tensions
        if self.limb is None:
            raise ValueError('no limb: construct the FrameEvaluator with limb=LimbLoad(...)')
        pulleys = np.asarray(pulleys, float).reshape(-1, 4, 3)
        P = self.points if points is None else np.asarray(points, float).reshape(-1, 3)
        w = self.limb.wrench if wrench is None else np.asarray(wrench, float).reshape(-1, 3)
        u, L, _ = self._geometry(pulleys, P)
        u = np.where(np.all(L > 1e-9, -1)[..., None, None], u, np.nan)
        cfg, floor = self.base, self.limb.floor
        return distribute_limb_tensions(u, P[None], self.limb.hip, self.limb.length, w[None], floor,
                                        min(floor, cfg.tension_min), cfg.tension_max)

    def limb_s_struc(self, pulleys, points=None, wrench=None):
        """(S_struc (n, m) of the limb plan's tensions, the plan): what the supervisor computes from them."""
        plan = self.limb_plan(pulleys, points, wrench)
        return self.evaluate_tensions(pulleys, plan.tensions, points).s_struc, plan

    # ---------------------------------------------------------------- objectives
    def objective(self, name: str, pulleys, penalty: float | None = None) -> np.ndarray:
        """Objective (n,) to minimise for pulleys (n, 4, 3) (see module doc)."""
        if name not in OBJECTIVES:
            raise ValueError(f'objective = {name!r}: expected one of {list(OBJECTIVES)}')
        pen = DEFAULT_PENALTY[name] if penalty is None else float(penalty)
        if name == 'limb_s_min':
            s, plan = self.limb_s_struc(pulleys)
            return -np.min(s, -1) + pen * (1.0 - np.mean(plan.floor_met, -1))
        if name == 'limb_floor':
            t = self.limb_highest_floor(pulleys)
            below = ~(t >= self.limb.floor - _LIMB_TOL)          # below the floor, NaN or -inf
            worst = np.min(np.where(np.isfinite(t), t, -self.base.tension_max), -1)
            return -worst + pen * np.mean(below, -1)
        v = self.evaluate(pulleys)
        share = np.mean(v.feasible, -1)
        if name == 's_min':
            base = -np.min(v.s_struc, -1)
        elif name == 's_mean':
            base = -np.mean(v.s_struc, -1)
        elif name == 'feasible':
            base = -share
        else:
            base = np.mean(np.where(np.isfinite(v.cond), v.cond, 1e6), -1)
        return base + pen * (1.0 - share)
