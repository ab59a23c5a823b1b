"""The load a limb on a hip puts on the cuff along a path (issue 18, the prosthetic-limb experiment).

The cuff at the end of the prosthetic leg of cdlr_sim.leg (knee locked, Dempster's split of the
limb's mass; the cuff's own mass), hinged at the hip and swung in the sagittal plane (about x,
E1's theta: 0 hanging, flexion toward +y). Along a path of the cuff (positions, velocities,
accelerations) the cables must supply the cuff's weight and inertia plus tau / L along the swing,

    tau = I_hip theta'' + b theta' + m g r_com sin(theta),

the hip torque that swings the limb, with I_hip its inertia about the hip, b the joint damping,
m its mass and r_com its centre of mass from the hip. The limb carries every force along itself
(cdlr_model.limb_statics imposes only the part perpendicular to it).

limb_model gives the locked leg's lumped numbers, e1_wrench the force along the path. Used by
cdlr_experiments.limb_margins (the tension margins per floor) and cdlr_design.frame_limb (the
frame optimised for the limb).
"""
from __future__ import annotations

import numpy as np

from .leg import leg_config, segment_parameters


def limb_model(leg_params=None) -> dict:
    """Mass, COM distance from the hip, inertia about the hip, joint damping, length of the locked leg."""
    p = leg_config({'variant': 'prosthetic', **(leg_params or {})})
    s = segment_parameters(p)
    m = s['m1'] + s['m2']
    r2 = s['L1'] + s['c2']
    return {'mass': m, 'com': (s['m1'] * s['c1'] + s['m2'] * r2) / m, 'length': s['L1'] + s['L2'],
            'inertia': s['I1'] + s['m1'] * s['c1'] ** 2 + s['I2'] + s['m2'] * r2 ** 2,
            'damping': p['joint_damping'], 'cuff_mass': p['cuff_mass'], 'hip': np.array(p['hip'], dtype=float)}


def e1_wrench(limb: dict, X, V, A, g: float = 9.81, patient_force=None) -> np.ndarray:
    """(n, 3): the force the cables must supply on the cuff along E1 (w = -(every non-cable force))."""
    rel = X - limb['hip']
    L = np.linalg.norm(rel, axis=1)
    tangent = np.column_stack([np.zeros(len(X)), -rel[:, 2], rel[:, 1]]) / L[:, None]     # d(ankle)/d(theta) / L
    theta = np.arctan2(rel[:, 1], -rel[:, 2])
    theta_d = np.sum(V * tangent, axis=1) / L
    theta_dd = np.sum(A * tangent, axis=1) / L
    tau = limb['inertia'] * theta_dd + limb['damping'] * theta_d + limb['mass'] * g * limb['com'] * np.sin(theta)
    w = limb['cuff_mass'] * (A - np.array([0.0, 0.0, -g])) + (tau / L)[:, None] * tangent
    if patient_force is not None:
        w = w - np.asarray(patient_force, dtype=float)
    return w
