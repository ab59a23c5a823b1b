"""Session presets: which true robot and which patient (docs/fidelity.md, "Presets").

A preset is a set of node parameters (the driver's `hardware` and patient_*, and for the
realistic hardware the supervisor's tracker consistency limit):

    ideal      the ideal hardware and the papers' patient stand-in, a constant 10 N on the
               10 kg point mass (the robot as the project simulated it before issue 11)
    paper      the published set-up (the 10 kg point mass, constant 10 N) on the realistic hardware:
               the hardware's own contribution to the errors, the patient kept as published
    realistic  the realistic hardware with the paper's physical set-up: the 10 kg prosthetic
               limb, knee locked, hanging from its hip, in the ankle cuff; the controller told
               the limb (its length and hip, as a therapist measures them: limb_statics'
               distribution, its start from hanging), the supervisor's index rule armed once the
               cables are pretensioned (start_pretension), and the driver's copy of that rule
               armed the same way on the same samples (index_arm_tension)

A session selects one with `graph: preset: NAME` (the launcher's --preset overrides it);
the parameters a session file sets itself are kept (so a session can put another patient
on top of a preset), and --set overrides both.
"""
from __future__ import annotations

# The supervisor's encoder kinematics use the nominal model: on the realistic robot they disagree with
# the tracker by the calibration and pulley errors (up to ~18 mm over E1, docs/fidelity.md): its 3 mm
# consistency check stops every realistic run at once, 15 mm stops E1 at 5.2 s. The realistic presets
# raise it to 25 mm (the fault benchmark on the realistic preset measures what that costs in detecting
# a frozen encoder).
_REALISTIC_SUPERVISOR = {'tracker_disagreement': 0.025}
# The prosthetic limb of seed 002 / spec experiments.md: thigh 0.42327 + calf 0.39681 m, knee locked, on
# E1's hip (cdlr_sim.leg's default hip); the controller's limb parameters (cdlr_control.controller).
_LIMB_CONTROLLER = {'limb_length': 0.82008, 'limb_hip': [0.25, 0.84, 1.2]}
# Hanging, the cables carry the 1 kg cuff (~5.3 N each): S_index is below S* before anything moves
# (docs/safety.md). The supervisor arms its index and slack rules once every measured tension has
# stayed >= 22 N (the controller's limb_floor 25 N - its 3 N start margin) for 0.5 s.
# Its limb rule (limb_overload, limb_length_mismatch) knows the same limb.
_LIMB_SUPERVISOR = {'start_pretension': 22.0, **_LIMB_CONTROLLER}
_LIMB_DRIVER = {'index_arm_tension': 22.0}    # the driver's copy of the index rule arms the same way
PRESETS: dict[str, dict] = {
    'ideal': {'cdlr_driver': {'hardware': 'ideal', 'patient_type': 'constant', 'patient_force': [0.0, 0.0, -10.0]}},
    'paper': {'cdlr_driver': {'hardware': 'realistic', 'patient_type': 'constant',
                              'patient_force': [0.0, 0.0, -10.0]},
              'cdlr_safety_supervisor': dict(_REALISTIC_SUPERVISOR)},
    'realistic': {'cdlr_driver': {'hardware': 'realistic', 'patient_type': 'leg',
                                  'patient_leg': '{variant: prosthetic}', **_LIMB_DRIVER},
                  'cdlr_fsmva': dict(_LIMB_CONTROLLER),
                  'cdlr_safety_supervisor': {**_REALISTIC_SUPERVISOR, **_LIMB_SUPERVISOR}},
}
PRESET_NAMES = tuple(PRESETS)


def preset_parameters(name: str) -> dict:
    """node name -> {parameter: value} of a preset (a copy); ValueError naming the preset if unknown."""
    if name not in PRESETS:
        raise ValueError(f'preset {name!r}: expected one of {list(PRESETS)}')
    return {node: {k: (list(v) if isinstance(v, list) else v) for k, v in values.items()}
            for node, values in PRESETS[name].items()}
