"""3 x 3 normal equations of one pose in plain Python floats (the 1 kHz paths: NumPy's per-call cost on
4 x 3 arrays is most of the time there). Rows are 3-tuples: cable directions or Jacobian rows."""
from __future__ import annotations


def gram_cofactors(rows) -> tuple[float, float, float, float, float, float, float]:
    """(c00, c01, c02, c11, c12, c22, det) of G = sum_i r_i r_i^T: G^-1 = C / det (C symmetric)."""
    a00 = a01 = a02 = a11 = a12 = a22 = 0.0
    for x, y, z in rows:
        a00 += x * x
        a01 += x * y
        a02 += x * z
        a11 += y * y
        a12 += y * z
        a22 += z * z
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    return c00, c01, c02, c11, c12, c22, a00 * c00 + a01 * c01 + a02 * c02


def least_squares_step(rows, res):
    """(J^T J)^-1 J^T r for rows J_i and residuals r_i; None when J^T J is singular (det <= 1e-15)."""
    c00, c01, c02, c11, c12, c22, det = gram_cofactors(rows)
    if not det > 1e-15:
        return None
    g0 = g1 = g2 = 0.0
    for (x, y, z), r in zip(rows, res):
        g0 += x * r
        g1 += y * r
        g2 += z * r
    return ((c00 * g0 + c01 * g1 + c02 * g2) / det, (c01 * g0 + c11 * g1 + c12 * g2) / det,
            (c02 * g0 + c12 * g1 + c22 * g2) / det)
