"""Cable length over a swivelling pulley of finite radius (spec fidelity.md, effect 2).

The model of CASPR's `BaseRotatingPulleyAttachment` and of Pott's WireX
`doInverseKinematicsPulleyEx`: the cable arrives at the pulley along a fixed
line (the swivel axis, the pulley frame's z axis, pointing in the direction the
cable travels from the drum into the pulley) and touches the sheave at the
anchor A on that axis; the sheave swivels about the axis so that its plane
contains P. In the pulley frame, b = R^T (P - A):

    b_xy = sqrt(b_x^2 + b_y^2),   q = b_xy - r_p,   BM^2 = q^2 + b_z^2
    l_f  = sqrt(BM^2 - r_p^2)                     (free segment C -> P)
    cos(beta) = (l_f b_z - r_p q) / BM^2,   sin(beta) = (r_p b_z + l_f q) / BM^2
    L    = r_p beta + l_f                         (wrapped arc + free segment)

which equals the published beta = acos(l_f / BM) + acos(b_z / BM) for b_xy > r_p
and needs no case split (beta from atan2, in [0, 2 pi)). The free segment
leaves the sheave at C in the direction e = sin(beta) (cos g, sin g, 0) +
cos(beta) (0, 0, 1) (pulley frame, azimuth g = atan2(b_y, b_x)); e is exactly
grad_P L, so dL/dt = e . P' and the cable pulls P along u = -R e (from P toward C).
As r_p -> 0 this is the point model L = |P - A|, u = (A - P) / |A - P|.

The length is measured from A; the fixed part between drum and A is in the
reference length. Valid where P is off the swivel axis (b_xy > 0); the
workspace of the CDLR keeps b_xy > 0.3 m.
"""
from __future__ import annotations

import math

import numpy as np


def pulley_frames(entry) -> np.ndarray:
    """Rotation matrices R (n, 3, 3) whose z column is the unit entry direction of each pulley.

    entry: one direction (3,) for every pulley or one per pulley (n, 3); the
    x axis is the world axis least aligned with z made orthogonal (the model is
    invariant to the azimuth origin).
    """
    e = np.atleast_2d(np.asarray(entry, dtype=float))
    out = np.empty((e.shape[0], 3, 3))
    for k, d in enumerate(e):
        z = d / np.linalg.norm(d)
        a = np.eye(3)[int(np.argmin(np.abs(z)))]
        x = a - (a @ z) * z
        x /= np.linalg.norm(x)
        out[k] = np.column_stack([x, np.cross(z, x), z])
    return out


def pulley_geometry(anchors, frames, radius, P):
    """(L, u, beta) of every cable at pose(s) P (..., 3).

    anchors (n, 3): A_i; frames (n, 3, 3): R_i (pulley_frames); radius: r_p (a
    number or (n,)). L (..., n) lengths from A_i; u (..., n, 3) unit vectors
    from P toward the exit point C_i; beta (..., n) wrap angles (rad).
    """
    A = np.asarray(anchors, dtype=float)
    R = np.asarray(frames, dtype=float)
    rp = np.broadcast_to(np.asarray(radius, dtype=float), (A.shape[0],))
    d = np.asarray(P, dtype=float)[..., None, :] - A                 # P - A
    b = np.einsum('nji,...nj->...ni', R, d)                           # R^T (P - A)
    bxy = np.hypot(b[..., 0], b[..., 1])
    q = bxy - rp
    bm2 = q * q + b[..., 2] ** 2
    lf = np.sqrt(bm2 - rp * rp)
    cb = (lf * b[..., 2] - rp * q) / bm2
    sb = (rp * b[..., 2] + lf * q) / bm2
    beta = np.arctan2(sb, cb)
    beta = np.where(beta < 0.0, beta + 2.0 * np.pi, beta)
    L = rp * beta + lf
    e_local = np.stack([sb * b[..., 0] / bxy, sb * b[..., 1] / bxy, cb], axis=-1)
    u = -np.einsum('nij,...nj->...ni', R, e_local)
    return L, u, beta


def pulley_lengths(anchors, frames, radius, P) -> np.ndarray:
    """Cable lengths (..., n) from each anchor over its pulley to P."""
    return pulley_geometry(anchors, frames, radius, P)[0]


class PulleySet:
    """pulley_geometry for one pose in plain Python floats: the control loop's 1 kHz calls on one pose
    (a tenth of the vectorised path's time there; test_pulleys checks that both agree)."""

    __slots__ = ('rows',)

    def __init__(self, anchors, frames, radius):
        A = np.asarray(anchors, dtype=float)
        R = np.asarray(frames, dtype=float)
        rp = np.broadcast_to(np.asarray(radius, dtype=float), (A.shape[0],))
        self.rows = [(tuple(a), tuple(tuple(row) for row in r), float(p))
                     for a, r, p in zip(A.tolist(), R.tolist(), rp.tolist())]

    def geometry(self, x: float, y: float, z: float):
        """(L, u, beta) at P = (x, y, z): lists of the lengths, the unit vectors (3-tuples) and the wrap angles."""
        Ls, us, betas = [], [], []
        two_pi = 2.0 * math.pi
        for (ax, ay, az), ((r00, r01, r02), (r10, r11, r12), (r20, r21, r22)), rp in self.rows:
            dx, dy, dz = x - ax, y - ay, z - az
            b0 = r00 * dx + r10 * dy + r20 * dz              # R^T (P - A)
            b1 = r01 * dx + r11 * dy + r21 * dz
            b2 = r02 * dx + r12 * dy + r22 * dz
            bxy = math.hypot(b0, b1)
            q = bxy - rp
            bm2 = q * q + b2 * b2
            lf = math.sqrt(bm2 - rp * rp)
            cb = (lf * b2 - rp * q) / bm2
            sb = (rp * b2 + lf * q) / bm2
            beta = math.atan2(sb, cb)
            if beta < 0.0:
                beta += two_pi
            e0, e1, e2 = sb * b0 / bxy, sb * b1 / bxy, cb
            Ls.append(rp * beta + lf)
            us.append((-(r00 * e0 + r01 * e1 + r02 * e2), -(r10 * e0 + r11 * e1 + r12 * e2),
                       -(r20 * e0 + r21 * e1 + r22 * e2)))
            betas.append(beta)
        return Ls, us, betas
