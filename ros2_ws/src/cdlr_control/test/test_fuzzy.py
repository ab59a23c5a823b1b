"""Fuzzy gain: rule table principles, surface, interpolation, scikit-fuzzy reference."""

import numpy as np
import pytest

from cdlr_control.fuzzy import (
    CENTRES,
    LABELS,
    FuzzyGain,
    FuzzyGainParams,
    cached_fuzzy_gain,
    centroid,
    memberships,
    rule_table,
    rule_table_labels,
)


@pytest.fixture(scope='module')
def fz():
    return cached_fuzzy_gain(FuzzyGainParams(s_scale=8.0, s_dot_scale=400.0, d_eps_max=240.0))


def test_rule_table_has_49_rules_and_the_documented_corners():
    t = rule_table()
    assert t.shape == (7, 7)
    labels = rule_table_labels()
    assert labels[0][0] == 'PB' and labels[6][6] == 'PB'      # far off, moving away: largest
    assert labels[3][3] == 'NB'                               # on the surface: smallest
    assert labels[6][0] == 'NS' and labels[5][0] == 'NM' and labels[4][0] == 'NB'
    assert np.array_equal(t, t[::-1, ::-1])                   # odd symmetry: fuz(-s, -s') = fuz(s, s')


def test_rule_table_obeys_the_two_principles():
    t = rule_table() - 3          # output index -3..3; rows s = -3..3, columns s' = -3..3
    for i in range(-3, 4):
        for j in range(-3, 4):
            o = t[i + 3, j + 3]
            if i * j > 0:
                # principle 1: moving away -> larger |s| and larger |s'| never lower the gain
                i2 = i + (1 if i > 0 else -1)
                j2 = j + (1 if j > 0 else -1)
                if -3 <= i2 <= 3:
                    assert t[i2 + 3, j + 3] >= o
                if -3 <= j2 <= 3:
                    assert t[i + 3, j2 + 3] >= o
            if i * j < 0:
                # principle 2: approaching -> reduced, the more so the closer (smaller |s|)
                i2 = i + (1 if i > 0 else -1)
                if -3 <= i2 <= 3:
                    assert t[i2 + 3, j + 3] >= o
                # and always below the departing cell with the same |s| and |s'|
                assert o < t[i + 3, -j + 3]
                assert o < t[i + 3, 3]     # ... and below the stalled cell (s' = 0)


def test_membership_functions_shapes():
    x = np.linspace(-1, 1, 2001)
    mu = memberships(x)
    assert mu.shape == (2001, 7)
    assert np.all((mu >= 0) & (mu <= 1))
    for k, c in enumerate(CENTRES):
        assert memberships(np.array([c]))[0, k] == pytest.approx(1.0)
    assert mu[0, 0] == 1.0 and mu[-1, 6] == 1.0          # Z- and S-shaped ends saturate
    assert np.all(mu.sum(axis=1) > 0.5)                   # every input is covered
    assert LABELS == ('NB', 'NM', 'NS', 'ZO', 'PS', 'PM', 'PB')


def test_output_range_and_extremes(fz):
    S = fz.surface
    assert S.min() >= 0.0 and S.max() <= fz.params.d_eps_max + 1e-12
    assert fz.gain(0.0, 0.0) == pytest.approx(0.0, abs=1e-9)
    assert fz.gain(1e3, 1e5) == pytest.approx(fz.params.d_eps_max)    # clipped to PB, PB
    assert fz.gain(-1e3, -1e5) == pytest.approx(fz.params.d_eps_max)
    rng = np.random.default_rng(1)
    v = fz.gain_array(rng.normal(0, 20, 5000), rng.normal(0, 1000, 5000))
    assert np.all((v >= 0) & (v <= fz.params.d_eps_max))
    assert fz.gain(float('nan'), 1.0) == 0.0


def test_surface_monotone_at_the_set_centres(fz):
    """At the centres the surface reproduces the table's ordering exactly."""
    c = CENTRES
    G = np.array([[fz.gain(a * fz.params.s_scale, b * fz.params.s_dot_scale) for b in c] for a in c])
    for i in range(4, 7):              # s > 0
        for j in range(4, 7):          # s' > 0: departing, nondecreasing in both
            if i < 6:
                assert G[i + 1, j] >= G[i, j] - 1e-9
            if j < 6:
                assert G[i, j + 1] >= G[i, j] - 1e-9
        for j in range(0, 3):          # s' < 0: approaching, nondecreasing in |s|
            if i < 6:
                assert G[i + 1, j] >= G[i, j] - 1e-9
            assert G[i, j] < G[i, 6 - j]
    assert np.allclose(G, G[::-1, ::-1])


def test_surface_monotone_on_the_grid_within_tolerance(fz):
    """Between the centres, Mamdani centroids wiggle slightly; bounded by 3 % of the range."""
    S = fz.surface / fz.params.d_eps_max
    n = S.shape[0]
    c = n // 2
    dep = S[c:, c:]                                   # s >= 0, s' >= 0
    assert np.diff(dep, axis=0).min() > -0.03
    assert np.diff(dep, axis=1).min() > -0.03
    app = S[c + 1:, :c]                                # s > 0, s' < 0: nondecreasing in s
    assert np.diff(app, axis=0).min() > -0.03
    assert np.all(app <= S[c + 1:, c:][:, ::-1][:, :c] + 1e-9)   # approaching <= departing mirror


def test_interpolated_surface_matches_direct_inference(fz):
    rng = np.random.default_rng(7)
    s = rng.uniform(-1.1, 1.1, 3000) * fz.params.s_scale
    sd = rng.uniform(-1.1, 1.1, 3000) * fz.params.s_dot_scale
    direct = fz.infer(s, sd)
    interp = fz.gain_array(s, sd)
    err = np.abs(direct - interp) / fz.params.d_eps_max
    assert err.max() < 0.04          # worst case ~2.4 % on a 101 x 101 grid
    assert err.mean() < 0.003
    scalar = np.array([fz.gain(a, b) for a, b in zip(s[:300], sd[:300])])
    assert np.allclose(scalar, interp[:300], atol=1e-12)


def test_direct_inference_is_bitwise_the_mamdani_definition_over_every_rule_and_set(fz):
    """The inference aggregates over each output set's support only; min and max do not round, so it must
    give the same bits as min/max over all 49 rules and all seven output sets on the whole universe."""
    rng = np.random.default_rng(3)
    s_n = np.concatenate([rng.uniform(-1.1, 1.1, 400), CENTRES, CENTRES + 1e-12])
    sd_n = np.concatenate([rng.uniform(-1.1, 1.1, 400), CENTRES[::-1], CENTRES])
    w = np.minimum(memberships(s_n)[:, :, None], memberships(sd_n)[:, None, :])      # (n, 7, 7)
    table = rule_table()
    act = np.stack([np.where(table == k, w, 0.0).max(axis=(1, 2)) for k in range(7)], axis=1)   # (n, 7)
    agg = np.minimum(act[:, :, None], fz.out_mf[None]).max(axis=1)                  # (n, Ny)
    assert np.array_equal(fz.infer_normalised(s_n, sd_n), centroid(fz.y, agg))


def test_direct_inference_matches_scikit_fuzzy_controlsystem(fz):
    from cdlr_control.fuzzy import skfuzzy_reference
    rng = np.random.default_rng(3)
    pts = np.vstack([rng.uniform(-1, 1, (10, 2)), [[0, 0], [1, 1], [-1, 0.5], [0.33, -0.66], [0.9, -0.1]]])
    ref = skfuzzy_reference(pts[:, 0], pts[:, 1])
    mine = fz.infer_normalised(pts[:, 0], pts[:, 1])
    assert np.max(np.abs(ref - mine)) < 2e-3       # same rules, same sampled output universe


def test_scalar_gain_equals_vectorised_surface(fz):
    """The per-motor scalar path (used at 1 kHz; timed in the benchmark) is the same surface."""
    s = np.array([0.3 * k % 7.0 - 3.5 for k in range(50)])
    sd = np.linspace(-20.0, 20.0, 50)
    assert np.allclose([fz.gain(a, b) for a, b in zip(s, sd)], fz.gain_array(s, sd), atol=1e-12)


def test_parameters_are_validated():
    with pytest.raises(ValueError, match='s_scale'):
        FuzzyGain(FuzzyGainParams(s_scale=0.0))
    with pytest.raises(ValueError, match='d_eps_max'):
        FuzzyGain(FuzzyGainParams(d_eps_max=-1.0))
    with pytest.raises(ValueError, match='grid'):
        FuzzyGain(FuzzyGainParams(grid=2))
