"""Mamdani fuzzy gain of the sliding-mode inner loop (control.md, "Fuzzy gain").

    d_eps = fuz(s, s_dot) in [0, d_eps_max]

Inputs: the sliding variable s (rad/s) and its rate s_dot (rad/s^2), each
divided by a scale factor and clipped to the normalised universe [-1, 1].
Seven linguistic sets per input, NB NM NS ZO PS PM PB, centred at
-1, -2/3, -1/3, 0, 1/3, 2/3, 1: NB is Z-shaped (1 at -1, 0 at -2/3), PB is
S-shaped (0 at 2/3, 1 at 1), the five inner sets are triangles. The output
uses the same seven sets on a normalised universe [-1, 1]; the centroid is
mapped affinely to [0, d_eps_max] so that the gain is never negative and
eps = xi_u + d_eps >= xi_u holds (the prototype finding: a symmetric output
range lets eps fall below xi_u and breaks the Lyapunov condition).

Inference: min for AND, min implication (clipping), max aggregation,
centroid defuzzification on a sampled output universe: exactly the defaults
of scikit-fuzzy's ControlSystem, which the tests use as the reference.

Rule table (this project's design, docs/controller.md): with i, j in -3..3
the indices of the s and s_dot sets (NB = -3 ... PB = +3), the output index is

    i = 0 (on the surface)              -> -3 (NB): minimum gain, no chattering
    i != 0, j = 0 (stalled off-surface) -> |i| - 3
    i * j > 0 (moving away, principle 1) -> |i| + |j| - 3   (grows with |s|, |s'|)
    i * j < 0 (approaching, principle 2) -> |i| - 4         (smaller, the closer)

so that for the same |s| an approaching state always gets less gain than a
stalled one, and a stalled one less than a departing one.

Direct inference (`FuzzyGain.infer`) is vectorised numpy (about 0.1-0.3 ms per
call); the control loop uses a precomputed control surface (default
101 x 101) with bilinear interpolation (`FuzzyGain.gain`, a pure-Python scalar
path of a few microseconds, and `FuzzyGain.gain_array` for arrays).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from cdlr_model.validation import check_number

LABELS = ('NB', 'NM', 'NS', 'ZO', 'PS', 'PM', 'PB')
CENTRES = np.linspace(-1.0, 1.0, 7)
_STEP = 1.0 / 3.0


def rule_index(i: int, j: int) -> int:
    """Output set index (-3..3) of the rule (s is set i, s_dot is set j), i, j in -3..3."""
    if i == 0:
        return -3
    if j == 0:
        return abs(i) - 3
    if i * j > 0:
        return abs(i) + abs(j) - 3
    return abs(i) - 4


def rule_table() -> np.ndarray:
    """(7, 7) int array of output set indices 0..6 (NB..PB); rows s NB..PB, columns s_dot NB..PB."""
    return np.array([[rule_index(i, j) + 3 for j in range(-3, 4)] for i in range(-3, 4)], dtype=int)


def rule_table_labels() -> list[list[str]]:
    """The rule table as labels, rows s NB..PB, columns s_dot NB..PB."""
    return [[LABELS[k] for k in row] for row in rule_table()]


# --- membership functions (same formulas as skfuzzy zmf / trimf / smf) -----
def zmf(x: np.ndarray, a: float, b: float) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    m = (a + b) / 2.0
    y = np.where(x <= a, 1.0, 0.0)
    t = (x - a) / (b - a)
    y = np.where((x > a) & (x < m), 1.0 - 2.0 * t * t, y)
    t2 = (x - b) / (b - a)
    y = np.where((x >= m) & (x <= b), 2.0 * t2 * t2, y)
    return y


def smf(x: np.ndarray, a: float, b: float) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    m = (a + b) / 2.0
    y = np.where(x >= b, 1.0, 0.0)
    t = (x - a) / (b - a)
    y = np.where((x > a) & (x <= m), 2.0 * t * t, y)
    t2 = (x - b) / (b - a)
    y = np.where((x > m) & (x < b), 1.0 - 2.0 * t2 * t2, y)
    return y


def trimf(x: np.ndarray, a: float, b: float, c: float) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    left = (x - a) / (b - a)
    right = (c - x) / (c - b)
    return np.clip(np.minimum(left, right), 0.0, 1.0)


def memberships(x: np.ndarray) -> np.ndarray:
    """Degrees of membership (..., 7) of normalised values x in NB..PB."""
    x = np.clip(np.asarray(x, dtype=float), -1.0, 1.0)
    out = [zmf(x, -1.0, -1.0 + _STEP)]
    for k in range(1, 6):
        c = CENTRES[k]
        out.append(trimf(x, c - _STEP, c, c + _STEP))
    out.append(smf(x, 1.0 - _STEP, 1.0))
    return np.stack(out, axis=-1)


def mf_parameters() -> list[tuple[str, str, tuple[float, ...]]]:
    """(label, shape, parameters) of the seven sets on [-1, 1] (for skfuzzy and the docs)."""
    params = [('NB', 'zmf', (-1.0, -1.0 + _STEP))]
    for k in range(1, 6):
        c = float(CENTRES[k])
        params.append((LABELS[k], 'trimf', (c - _STEP, c, c + _STEP)))
    params.append(('PB', 'smf', (1.0 - _STEP, 1.0)))
    return params


def centroid(y: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """Centroid of piecewise-linear membership curves mu (..., Ny) on samples y (Ny,).

    Exact area/moment of the linear interpolant, the same as skfuzzy.defuzz centroid.
    """
    y1, y2 = y[:-1], y[1:]
    m1, m2 = mu[..., :-1], mu[..., 1:]
    w = y2 - y1
    area = 0.5 * w * (m1 + m2)
    moment = area * y1 + w * w * (m1 + 2.0 * m2) / 6.0
    a = area.sum(axis=-1)
    return moment.sum(axis=-1) / np.maximum(a, np.finfo(float).eps)


@dataclass(frozen=True)
class FuzzyGainParams:
    s_scale: float = 5.0         # rad/s: |s| at which s is 'big' (PB/NB)
    s_dot_scale: float = 500.0   # rad/s^2: |s'| at which s' is 'big'
    d_eps_max: float = 100.0     # rad/s^2: largest fuzzy increment of the switching gain
    grid: int = 101              # control-surface resolution per axis
    output_points: int = 201     # samples of the output universe for the centroid

    def validate(self) -> None:
        check_number('s_scale', self.s_scale, 0.0, lo_open=True)
        check_number('s_dot_scale', self.s_dot_scale, 0.0, lo_open=True)
        check_number('d_eps_max', self.d_eps_max, 0.0)
        check_number('grid', self.grid, 3, 2001, integer=True)
        check_number('output_points', self.output_points, 21, 10001, integer=True)


class FuzzyGain:
    """The fuzzy switching-gain increment d_eps = fuz(s, s_dot)."""

    def __init__(self, params: FuzzyGainParams | None = None, **kwargs):
        params = params if params is not None else FuzzyGainParams(**kwargs)
        params.validate()
        self.params = params
        self.y = np.linspace(-1.0, 1.0, params.output_points)
        self.out_mf = memberships(self.y).T                        # (7, Ny)
        table = rule_table()
        # the rules (flat indices i * 7 + j of the firing strengths) of each output set k
        self._rules_of = [np.flatnonzero(table.ravel() == k) for k in range(7)]
        # the output samples where set k is above zero: the aggregation takes its max only there (the
        # other sets clip to 0 and the firing strengths are >= 0, so the result is the same bits)
        self._support_of = [slice(int(nz[0]), int(nz[-1]) + 1) for nz in (np.flatnonzero(m > 0.0)
                                                                           for m in self.out_mf)]
        # normalisation of the centroid: a lone NB rule gives y_lo, a lone PB rule y_hi
        self.y_lo = float(centroid(self.y, self.out_mf[0]))
        self.y_hi = float(centroid(self.y, self.out_mf[6]))
        self._build_surface()

    # ---- direct inference ---------------------------------------------------
    def infer_normalised(self, s_n, sd_n) -> np.ndarray:
        """Raw centroid in [-1, 1] for normalised inputs (broadcast arrays)."""
        s_n, sd_n = np.broadcast_arrays(np.asarray(s_n, dtype=float), np.asarray(sd_n, dtype=float))
        shape = s_n.shape
        a_s = memberships(s_n.ravel())                               # (N, 7)
        a_d = memberships(sd_n.ravel())                              # (N, 7)
        out = np.empty(a_s.shape[0])
        chunk = 2048
        for k0 in range(0, a_s.shape[0], chunk):
            ws = a_s[k0:k0 + chunk]
            wd = a_d[k0:k0 + chunk]
            w = np.minimum(ws[:, :, None], wd[:, None, :]).reshape(-1, 49)   # (n, 49) firing strengths
            agg = np.zeros((w.shape[0], self.y.size))                     # (n, Ny)
            for k in range(7):
                act = w[:, self._rules_of[k]].max(axis=1)                 # (n,) max of set k's rules
                sl = self._support_of[k]
                np.maximum(agg[:, sl], np.minimum(act[:, None], self.out_mf[k, sl]), out=agg[:, sl])
            out[k0:k0 + chunk] = centroid(self.y, agg)
        return out.reshape(shape)

    def normalise_output(self, y) -> np.ndarray:
        """Map a raw centroid to [0, d_eps_max]."""
        t = (np.asarray(y, dtype=float) - self.y_lo) / (self.y_hi - self.y_lo)
        return self.params.d_eps_max * np.clip(t, 0.0, 1.0)

    def infer(self, s, s_dot) -> np.ndarray:
        """Direct Mamdani inference d_eps(s, s_dot) (vectorised, physical units)."""
        p = self.params
        s_n = np.clip(np.asarray(s, dtype=float) / p.s_scale, -1.0, 1.0)
        sd_n = np.clip(np.asarray(s_dot, dtype=float) / p.s_dot_scale, -1.0, 1.0)
        return self.normalise_output(self.infer_normalised(s_n, sd_n))

    # ---- control surface ----------------------------------------------------
    def _build_surface(self) -> None:
        n = self.params.grid
        self.grid = np.linspace(-1.0, 1.0, n)
        S, D = np.meshgrid(self.grid, self.grid, indexing='ij')
        self.surface = self.normalise_output(self.infer_normalised(S, D))   # (n, n), rows s
        self._flat = [float(v) for v in self.surface.ravel()]
        self._n = n
        self._half = (n - 1) / 2.0
        self._inv_s = 1.0 / self.params.s_scale
        self._inv_d = 1.0 / self.params.s_dot_scale

    def gain(self, s: float, s_dot: float) -> float:
        """Bilinear interpolation of the control surface (scalar fast path)."""
        x = s * self._inv_s
        y = s_dot * self._inv_d
        if x > 1.0:
            x = 1.0
        elif x < -1.0:
            x = -1.0
        elif x != x:                       # NaN -> most conservative: no extra gain
            return 0.0
        if y > 1.0:
            y = 1.0
        elif y < -1.0:
            y = -1.0
        elif y != y:
            return 0.0
        fx = (x + 1.0) * self._half
        fy = (y + 1.0) * self._half
        n = self._n
        i = int(fx)
        j = int(fy)
        if i > n - 2:
            i = n - 2
        if j > n - 2:
            j = n - 2
        tx = fx - i
        ty = fy - j
        f = self._flat
        k = i * n + j
        v00 = f[k]
        v01 = f[k + 1]
        v10 = f[k + n]
        v11 = f[k + n + 1]
        return (v00 * (1.0 - tx) * (1.0 - ty) + v10 * tx * (1.0 - ty)
                + v01 * (1.0 - tx) * ty + v11 * tx * ty)

    def gain_array(self, s, s_dot) -> np.ndarray:
        """Vectorised bilinear interpolation of the control surface."""
        x = np.clip(np.asarray(s, dtype=float) * self._inv_s, -1.0, 1.0)
        y = np.clip(np.asarray(s_dot, dtype=float) * self._inv_d, -1.0, 1.0)
        x, y = np.broadcast_arrays(x, y)
        fx = (x + 1.0) * self._half
        fy = (y + 1.0) * self._half
        i = np.minimum(fx.astype(int), self._n - 2)
        j = np.minimum(fy.astype(int), self._n - 2)
        tx = fx - i
        ty = fy - j
        S = self.surface
        out = (S[i, j] * (1 - tx) * (1 - ty) + S[i + 1, j] * tx * (1 - ty)
               + S[i, j + 1] * (1 - tx) * ty + S[i + 1, j + 1] * tx * ty)
        return np.where(np.isnan(x) | np.isnan(y), 0.0, out)


@functools.lru_cache(maxsize=16)
def cached_fuzzy_gain(params: FuzzyGainParams) -> FuzzyGain:
    """A shared FuzzyGain per parameter set (the surface is read-only; building it takes ~20-40 ms)."""
    return FuzzyGain(params)


def skfuzzy_reference(points_s_n, points_sd_n, output_points: int = 201,
                      input_points: int = 2001) -> np.ndarray:
    """Raw centroids from scikit-fuzzy's ControlSystem for normalised inputs.

    The reference implementation of the same rule base (slow: ~0.3 s per call
    in the prototype; for tests and documentation only).
    """
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    u_in = np.linspace(-1.0, 1.0, input_points)
    u_out = np.linspace(-1.0, 1.0, output_points)
    s = ctrl.Antecedent(u_in, 's')
    sd = ctrl.Antecedent(u_in, 'sd')
    out = ctrl.Consequent(u_out, 'd_eps', defuzzify_method='centroid')
    for var, universe in ((s, u_in), (sd, u_in), (out, u_out)):
        for label, shape, prm in mf_parameters():
            if shape == 'zmf':
                var[label] = fuzz.zmf(universe, *prm)
            elif shape == 'smf':
                var[label] = fuzz.smf(universe, *prm)
            else:
                var[label] = fuzz.trimf(universe, list(prm))
    table = rule_table()
    rules = [ctrl.Rule(s[LABELS[i]] & sd[LABELS[j]], out[LABELS[table[i, j]]])
             for i in range(7) for j in range(7)]
    sim = ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules))
    res = []
    for a, b in zip(np.ravel(points_s_n), np.ravel(points_sd_n)):
        sim.input['s'] = float(a)
        sim.input['sd'] = float(b)
        sim.compute()
        res.append(sim.output['d_eps'])
    return np.asarray(res)
