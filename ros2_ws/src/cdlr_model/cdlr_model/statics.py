"""Statics and tension distribution of the point-mass CDLR (model.md, "Statics").

Equilibrium of P with A = [u_1 .. u_4] (3x4, u_i from P toward pulley b_i):

    A T + s A t_e + F_ext = 0,    s = +1 ('physical'), s = -1 ('paper')

The four tensions have one redundant degree of freedom: T = A^+ w + lambda n
with w = -F_ext - s A t_e and n the unit null vector of A. The papers pick the
minimum-variance tensions; the variance is a quadratic in lambda, so the
bounded optimum is its unconstrained minimiser clipped to the lambda interval
allowed by T_min <= T_i <= T_max (closed form, no iterative QP). An empty
interval means the pose is not wrench-feasible; then the unconstrained
minimum-variance solution is returned with feasible=False.

Everything is vectorised over a batch of poses (..., 3) with explicit 3x3
formulas (no LinAlgError can escape from one bad row and poison the batch):
rows with non-finite input or degenerate geometry (P on a pulley, all cables
coplanar) come out as NaN tensions with feasible=False.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import ELASTIC_SIGNS, RobotConfig
from .linalg3 import gram_cofactors

# |n_raw| = sqrt(det(A A^T)) below this: the cable directions do not span 3-D.
_RANK_EPS = 1e-10
# Cable length below this (m): P sits on a pulley, direction undefined.
_LENGTH_EPS = 1e-9
# Tolerance (N) of the lambda interval test; absorbs round-off at the bounds.
_FEAS_TOL = 1e-9


@dataclass(frozen=True)
class TensionDistribution:
    """Result of distribute_tensions; all arrays broadcast over the batch shape."""
    tensions: np.ndarray     # (..., 4) min-variance tensions (clipped lambda); unconstrained where infeasible
    feasible: np.ndarray     # (...) bool, a lambda exists with T_min <= T <= T_max
    elastic: np.ndarray      # (..., 4) t_e used in the equilibrium
    lam: np.ndarray          # (...) null-space coefficient of `tensions`
    null_vector: np.ndarray  # (..., 4) unit null vector n of A (sign fixed, see _null_vectors)
    lam_unconstrained: np.ndarray  # (...) minimiser of the variance without bounds
    lam_low: np.ndarray      # (...) lower end of the lambda interval allowed by the bounds
    lam_high: np.ndarray     # (...) upper end (lam_low > lam_high: infeasible)
    elastic_sign: str = 'physical'


def resolve_elastic_sign(config: RobotConfig, elastic_sign: str | None) -> float:
    """+1.0 for 'physical', -1.0 for 'paper'; None takes the config's choice."""
    name = config.elastic_sign if elastic_sign is None else elastic_sign
    if name not in ELASTIC_SIGNS:
        raise ValueError(f'elastic_sign = {name!r}: expected one of {list(ELASTIC_SIGNS)}')
    return 1.0 if name == 'physical' else -1.0


def cable_geometry(pulleys: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, L, ok) without raising: u (..., 4, 3), L (..., 4), ok (...) bool.

    Unlike kinematics.unit_vectors this never raises, because one pose on a
    pulley (or a NaN row) must not abort a batch; such rows get NaN and ok=False.
    """
    P = np.asarray(P, dtype=float)
    vec = np.asarray(pulleys, dtype=float) - P[..., None, :]
    L = np.sqrt(vec[..., 0] ** 2 + vec[..., 1] ** 2 + vec[..., 2] ** 2)
    ok = np.all(np.isfinite(P), axis=-1) & np.all(L > _LENGTH_EPS, axis=-1)
    with np.errstate(divide='ignore', invalid='ignore'):
        u = vec / L[..., None]
    u = np.where(ok[..., None, None], u, np.nan)
    return u, L, ok


def _null_vectors(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit null vectors of A = u^T (3x4) by cofactors, and |n_raw|.

    n_j = (-1)^j det(A without column j); A n = 0 by Laplace expansion and
    |n_raw|^2 = det(A A^T) (Cauchy-Binet), so |n_raw| doubles as a rank test.
    The sign is arbitrary; it is fixed (n . (1, -1, 1, -1) >= 0, else first
    non-zero component positive) only so that lam is reproducible. The
    tensions do not depend on it.
    """
    x, y, z = u[..., 0], u[..., 1], u[..., 2]            # (..., 4) components
    # 2x2 minors of the (x, y) rows for every column pair, then expand along z.
    m = {(i, j): x[..., i] * y[..., j] - x[..., j] * y[..., i]
         for i in range(4) for j in range(i + 1, 4)}

    def det3(i, j, k):                                    # det [a_i a_j a_k], i < j < k
        return z[..., i] * m[j, k] - z[..., j] * m[i, k] + z[..., k] * m[i, j]

    n = np.stack([det3(1, 2, 3), -det3(0, 2, 3), det3(0, 1, 3), -det3(0, 1, 2)], axis=-1)
    norm = np.sqrt(sum4(n * n))
    with np.errstate(divide='ignore', invalid='ignore'):
        n = n / norm[..., None]
    ref = n[..., 0] - n[..., 1] + n[..., 2] - n[..., 3]
    first = np.take_along_axis(n, np.argmax(np.abs(n) > 1e-9, axis=-1)[..., None], axis=-1)[..., 0]
    sign = np.where(np.abs(ref) > 1e-6, np.sign(ref), np.where(first < 0, -1.0, 1.0))
    return n * sign[..., None], norm


def sum4(a: np.ndarray) -> np.ndarray:
    """Sum over the last axis of length 4 (numpy reductions over a short last axis are slow)."""
    return a[..., 0] + a[..., 1] + a[..., 2] + a[..., 3]


def _At(u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """A^T y = (u_i . y)_i, (..., 4)."""
    return u[..., 0] * y[..., 0, None] + u[..., 1] * y[..., 1, None] + u[..., 2] * y[..., 2, None]


def _A(u: np.ndarray, T: np.ndarray) -> np.ndarray:
    """A T = sum_i T_i u_i, (..., 3)."""
    return np.stack([sum4(u[..., c] * T) for c in range(3)], axis=-1)


def _pinv_apply(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """A^+ w = A^T (A A^T)^{-1} w for A = u^T, explicit symmetric 3x3 inverse.

    One step of iterative refinement keeps the equilibrium residual at
    round-off even where A A^T is poorly conditioned (P near pulley height).
    """
    x, y, z = u[..., 0], u[..., 1], u[..., 2]
    mxx, myy, mzz = sum4(x * x), sum4(y * y), sum4(z * z)
    mxy, mxz, myz = sum4(x * y), sum4(x * z), sum4(y * z)
    cxx = myy * mzz - myz * myz                          # adjugate (symmetric)
    cyy = mxx * mzz - mxz * mxz
    czz = mxx * myy - mxy * mxy
    cxy = mxz * myz - mxy * mzz
    cxz = mxy * myz - mxz * myy
    cyz = mxy * mxz - mxx * myz
    det = mxx * cxx + mxy * cxy + mxz * cxz

    def solve(r):
        with np.errstate(divide='ignore', invalid='ignore'):
            return np.stack([(cxx * r[..., 0] + cxy * r[..., 1] + cxz * r[..., 2]) / det,
                             (cxy * r[..., 0] + cyy * r[..., 1] + cyz * r[..., 2]) / det,
                             (cxz * r[..., 0] + cyz * r[..., 1] + czz * r[..., 2]) / det], axis=-1)

    T = _At(u, solve(w))
    return T + _At(u, solve(w - _A(u, T)))


def elastic_forces(config: RobotConfig, P: np.ndarray, dP: np.ndarray | None = None) -> np.ndarray:
    """Spring forces t_e (..., 4) of the BM elastic elements, zeros for group 'none'.

    t_e = k_e (L - L_e0) + c_e dL/dt, positive = pulls P toward b_i (model.md).
    """
    P = np.asarray(P, dtype=float)
    group = config.elastic
    shape = P.shape[:-1] + (config.n_cables,)
    if group is None:
        return np.zeros(shape)
    u, L, _ = cable_geometry(config.pulleys, P)
    t_e = group.stiffness * (L - group.free_length)
    if dP is not None and group.damping != 0.0:
        dL = -_At(u, np.asarray(dP, dtype=float))
        t_e = t_e + group.damping * dL
    return np.broadcast_to(t_e, shape).copy()


def _bounded_min_variance(T0: np.ndarray, n: np.ndarray, t_min, t_max):
    """Closed-form min-variance lambda on T = T0 + lambda n with bounds.

    var(lambda) = (1/4) |c + lambda d|^2 with c, d the centred T0, n, so the
    minimiser is -(c.d)/(d.d); each bound T_min <= T0_i + lambda n_i <= T_max
    is a half-line in lambda (a cable with n_i ~ 0 just has to be in range).
    Returns (lam, lam_star, lo, hi, feasible).
    """
    c = T0 - 0.25 * sum4(T0)[..., None]
    d = n - 0.25 * sum4(n)[..., None]
    dd = sum4(d * d)
    with np.errstate(divide='ignore', invalid='ignore'):
        lam_star = np.where(dd > 1e-15, -sum4(c * d) / dd, 0.0)
        pos = n > 1e-12
        neg = n < -1e-12
        a = (t_min - T0) / n                               # lambda where T_i = T_min
        b = (t_max - T0) / n                               # lambda where T_i = T_max
        flat_ok = (T0 >= t_min - _FEAS_TOL) & (T0 <= t_max + _FEAS_TOL)
        low_i = np.where(pos, a, np.where(neg, b, np.where(flat_ok, -np.inf, np.inf)))
        high_i = np.where(pos, b, np.where(neg, a, np.where(flat_ok, np.inf, -np.inf)))
    lo = np.max(low_i, axis=-1)
    hi = np.min(high_i, axis=-1)
    feasible = lo <= hi + _FEAS_TOL
    lam = np.where(feasible, np.clip(lam_star, lo, np.maximum(lo, hi)), lam_star)
    return lam, lam_star, lo, hi, feasible & np.isfinite(lam)


def distribute_tensions(config: RobotConfig, P: np.ndarray, external_force: np.ndarray,
                        dP: np.ndarray | None = None, t_min: float | None = None,
                        t_max: float | None = None, elastic_sign: str | None = None,
                        ) -> TensionDistribution:
    """Minimum-variance cable tensions holding P against external_force.

    external_force (3,) or (..., 3) is the total non-cable force on P (gravity
    included, e.g. config.analysis_external_force). Bounds default to the
    config's tension range. Vectorised; see the module docstring for the
    method and for how infeasible / degenerate rows are reported.
    """
    s = resolve_elastic_sign(config, elastic_sign)
    t_min = config.tension_min if t_min is None else float(t_min)
    t_max = config.tension_max if t_max is None else float(t_max)
    P = np.asarray(P, dtype=float)
    F = np.asarray(external_force, dtype=float)
    if P.shape == (3,) and F.shape == (3,) and (dP is None or np.shape(dP) == (3,)):
        return _distribute_scalar(config, P, F, dP, t_min, t_max, s)
    shape = np.broadcast_shapes(P.shape[:-1], F.shape[:-1])
    P = np.broadcast_to(P, shape + (3,))
    F = np.broadcast_to(F, shape + (3,))
    with np.errstate(invalid='ignore', divide='ignore', over='ignore'):
        u, _, ok = cable_geometry(config.pulleys, P)
        t_e = elastic_forces(config, P, dP)
        w = -F - s * _A(u, t_e)
        n, n_norm = _null_vectors(u)
        ok = ok & (n_norm > _RANK_EPS) & np.all(np.isfinite(F), axis=-1) & np.all(np.isfinite(t_e), axis=-1)
        T0 = _pinv_apply(u, w)
        lam, lam_star, lo, hi, feasible = _bounded_min_variance(T0, n, t_min, t_max)
        tensions = T0 + lam[..., None] * n
    nan = np.nan
    return TensionDistribution(
        tensions=np.where(ok[..., None], tensions, nan),
        feasible=np.asarray(feasible & ok),
        elastic=t_e,
        lam=np.where(ok, lam, nan),
        null_vector=np.where(ok[..., None], n, nan),
        lam_unconstrained=np.where(ok, lam_star, nan),
        lam_low=np.where(ok, lo, nan),
        lam_high=np.where(ok, hi, nan),
        elastic_sign='physical' if s > 0 else 'paper',
    )


def _distribute_scalar(config, P, F, dP, t_min, t_max, s) -> TensionDistribution:
    """distribute_tensions for one pose in plain Python floats (~20x faster than
    the vectorised path on a single pose; tested to agree with it).

    The same steps as the vectorised path: cable directions and spring forces,
    the wrench w, the null vector n, T0 = A^+ w, the bounded minimum variance.
    """
    nan = math.nan
    sign_name = 'physical' if s > 0 else 'paper'
    x, y, z = (float(v) for v in P)
    fx, fy, fz = (float(v) for v in F)
    vx, vy, vz = (0.0, 0.0, 0.0) if dP is None else (float(v) for v in dP)
    group = config.elastic
    ok = all(math.isfinite(v) for v in (x, y, z, fx, fy, fz, vx, vy, vz))
    u, te, on_pulley = _scalar_cables(config.pulleys.tolist(), group, x, y, z, vx, vy, vz)
    ok = ok and not on_pulley
    elastic = np.zeros(4) if group is None else (np.array(te) if ok else np.full(4, nan))
    # w = -F - s A t_e
    w = [-fx, -fy, -fz]
    for ui, ti in zip(u, te):
        for c in range(3):
            w[c] -= s * ti * ui[c]
    n, norm = _scalar_null_vector(u)
    if not (ok and norm > _RANK_EPS):
        return TensionDistribution(np.full(4, nan), np.array(False), elastic, np.array(nan), np.full(4, nan),
                                   np.array(nan), np.array(nan), np.array(nan), sign_name)
    n = _scalar_fixed_sign([v / norm for v in n])
    T0 = _scalar_pinv_refined(u, w)
    lam, lam_star, lo, hi, feasible = _scalar_bounded_min_variance(T0, n, t_min, t_max)
    T = np.array([t + lam * nv for t, nv in zip(T0, n)])
    return TensionDistribution(T, np.array(bool(feasible and math.isfinite(lam))), elastic, np.array(lam),
                               np.array(n), np.array(lam_star), np.array(lo), np.array(hi), sign_name)


def _scalar_cables(pulleys, group, x, y, z, vx, vy, vz):
    """Unit vectors u_i (P toward b_i) and spring forces t_e of one pose (see elastic_forces).

    Returns (u, te, on_pulley); a cable of length ~0 (P on its pulley) gets
    L = 1 so that nothing divides by zero, and on_pulley = True.
    """
    ke, le0, ce = (0.0, 0.0, 0.0) if group is None else (group.stiffness, group.free_length, group.damping)
    u, te = [], []
    on_pulley = False
    for bx, by, bz in pulleys:
        dx, dy, dz = bx - x, by - y, bz - z
        L = math.sqrt(dx * dx + dy * dy + dz * dz)
        if not L > _LENGTH_EPS:
            on_pulley, L = True, 1.0
        ui = (dx / L, dy / L, dz / L)
        u.append(ui)
        te.append(0.0 if group is None else ke * (L - le0) - ce * (ui[0] * vx + ui[1] * vy + ui[2] * vz))
    return u, te, on_pulley


def _det3(a, b, c):
    """det [a b c] of three 3-vectors."""
    return (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
            + a[2] * (b[0] * c[1] - b[1] * c[0]))


def _scalar_null_vector(u):
    """Null vector of A by cofactors, not normalised, and its norm (see _null_vectors)."""
    n = [_det3(u[1], u[2], u[3]), -_det3(u[0], u[2], u[3]), _det3(u[0], u[1], u[3]), -_det3(u[0], u[1], u[2])]
    return n, math.sqrt(sum(v * v for v in n))


def _scalar_fixed_sign(n):
    """The unit null vector n with the sign rule of _null_vectors."""
    ref = n[0] - n[1] + n[2] - n[3]
    if abs(ref) > 1e-6:
        sg = 1.0 if ref > 0 else -1.0
    else:
        first = next((v for v in n if abs(v) > 1e-9), 1.0)
        sg = -1.0 if first < 0 else 1.0
    return [sg * v for v in n]


def _scalar_pinv_refined(u, w):
    """A^+ w with one refinement step (see _pinv_apply)."""
    cxx, cxy, cxz, cyy, cyz, czz, det = gram_cofactors(u)      # (A A^T)^-1 = C / det

    def pinv(r):
        yx = (cxx * r[0] + cxy * r[1] + cxz * r[2]) / det
        yy = (cxy * r[0] + cyy * r[1] + cyz * r[2]) / det
        yz = (cxz * r[0] + cyz * r[1] + czz * r[2]) / det
        return [ui[0] * yx + ui[1] * yy + ui[2] * yz for ui in u]

    T0 = pinv(w)
    rx, ry, rz = 0.0, 0.0, 0.0
    for ti, (ux, uy, uz) in zip(T0, u):
        rx += ti * ux
        ry += ti * uy
        rz += ti * uz
    return [a + b for a, b in zip(T0, pinv([w[0] - rx, w[1] - ry, w[2] - rz]))]


def _scalar_bounded_min_variance(T0, n, t_min, t_max):
    """Closed-form min-variance lambda with bounds (see _bounded_min_variance).

    Returns (lam, lam_star, lo, hi, feasible); feasible does not yet require a finite lam.
    """
    mt, mn = sum(T0) / 4.0, sum(n) / 4.0
    d = [v - mn for v in n]
    dd = sum(v * v for v in d)
    lam_star = -sum((t - mt) * dv for t, dv in zip(T0, d)) / dd if dd > 1e-15 else 0.0
    lo, hi = -math.inf, math.inf
    for t, nv in zip(T0, n):
        if nv > 1e-12:
            lo, hi = max(lo, (t_min - t) / nv), min(hi, (t_max - t) / nv)
        elif nv < -1e-12:
            lo, hi = max(lo, (t_max - t) / nv), min(hi, (t_min - t) / nv)
        elif not (t_min - _FEAS_TOL <= t <= t_max + _FEAS_TOL):
            lo, hi = math.inf, -math.inf
    feasible = lo <= hi + _FEAS_TOL
    lam = min(max(lam_star, lo), max(lo, hi)) if feasible else lam_star
    return lam, lam_star, lo, hi, feasible


def equilibrium_residual(config: RobotConfig, P: np.ndarray, tensions: np.ndarray,
                         external_force: np.ndarray, elastic: np.ndarray | None = None,
                         elastic_sign: str | None = None) -> np.ndarray:
    """A T + s A t_e + F_ext (..., 3); zero at static equilibrium (for tests/diagnostics)."""
    s = resolve_elastic_sign(config, elastic_sign)
    u, _, _ = cable_geometry(config.pulleys, P)
    t_e = elastic_forces(config, P) if elastic is None else np.asarray(elastic, dtype=float)
    total = np.asarray(tensions, dtype=float) + s * t_e
    return _A(u, total) + np.asarray(external_force, dtype=float)
