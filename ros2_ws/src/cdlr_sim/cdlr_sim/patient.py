"""Simulated patient and disturbance forces on P.

Every model has force(t, P, V) -> (3,) ndarray (N, global frame, acting on
the traction point P).

* ZeroForce: no force.
* ConstantForce(vector, start_time=0, ramp_time=0): E1's patient stand-in is
  ConstantForce((0, 0, -10)): 10 N downward, which opposes the rising ankle
  (active training, 0-7.3 s) and follows the falling one (passive training).
  An optional smooth ramp from start_time avoids a force step.
* ScriptedForce(segments, ramp_time=0.1, start_time=0): a sum of segments
  (t_start, t_end, vector[, ramp_time]); each is zero outside [t_start,
  t_end] and ramps in and out smoothly (quintic smoothstep, C2) over its ramp
  time, inside the segment; overlapping segments add; start_time shifts all
  segments.
* SpringDamperForce(anchor, stiffness, damping): a patient resisting motion,
  F = -K (P - anchor) - B V (K, B scalars or 3-vectors, per axis).
* SumForce(models): the sum of several models.

make_patient(spec) / force_from_dict(spec) build a model from a mapping (the
form used in YAML files), e.g.

    {'type': 'constant', 'vector': [0, 0, -10], 'start_time': 0.0, 'ramp_time': 0.5}
    {'type': 'scripted', 'ramp_time': 0.2,
     'segments': [{'start': 2, 'end': 4, 'vector': [5, 0, 0]}, [6, 8, [0, 0, -10]]]}
    {'type': 'spring_damper', 'anchor': [0.25, 0.84, 0.5], 'stiffness': 200, 'damping': 20}
    {'type': 'sum', 'terms': [ ... ]}
    {'type': 'none'}          (other keys are ignored for 'none')
"""
from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

import numpy as np


def smoothstep(x):
    """Quintic smoothstep 10x^3 - 15x^4 + 6x^5 on [0, 1] (0 below, 1 above); C2."""
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


def _vec3(value, name) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{name} = {value!r}: expected 3 finite numbers') from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f'{name} = {value!r}: expected 3 finite numbers')
    return arr.copy()


def _nonneg(value, name) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} = {value!r}: expected a number >= 0') from None
    if not (math.isfinite(v) and v >= 0):
        raise ValueError(f'{name} = {value!r}: expected a number >= 0')
    return v


class ForceModel:
    def force(self, t: float, P=None, V=None) -> np.ndarray:
        raise NotImplementedError

    def __add__(self, other: 'ForceModel') -> 'SumForce':
        return SumForce([self, other])


class ZeroForce(ForceModel):
    def force(self, t, P=None, V=None):
        return np.zeros(3)

    def __repr__(self):
        return 'ZeroForce()'


class ConstantForce(ForceModel):
    """A constant vector from start_time on, ramped in smoothly over ramp_time (0 = step)."""

    def __init__(self, vector: Sequence[float], start_time: float = 0.0, ramp_time: float = 0.0):
        self.vector = _vec3(vector, 'vector')
        self.start_time = float(start_time)
        if not math.isfinite(self.start_time):
            raise ValueError(f'start_time = {start_time!r}: must be finite')
        self.ramp_time = _nonneg(ramp_time, 'ramp_time')

    def weight(self, t: float) -> float:
        if t < self.start_time:
            return 0.0
        if self.ramp_time == 0.0:
            return 1.0
        return float(smoothstep((t - self.start_time) / self.ramp_time))

    def force(self, t, P=None, V=None):
        return self.weight(float(t)) * self.vector

    def __repr__(self):
        return f'ConstantForce({self.vector.tolist()}, start_time={self.start_time}, ramp_time={self.ramp_time})'


class ScriptedForce(ForceModel):
    """Sum of segments (t_start, t_end, vector[, ramp_time]) with smooth ramps inside each segment."""

    def __init__(self, segments: Iterable, ramp_time: float = 0.1, start_time: float = 0.0):
        shift = float(start_time)
        if not math.isfinite(shift):
            raise ValueError(f'start_time = {start_time!r}: must be finite')
        default_ramp = _nonneg(ramp_time, 'ramp_time')
        segs = []
        for k, seg in enumerate(segments):
            name = f'segments[{k}]'
            if isinstance(seg, Mapping):
                unknown = set(seg) - {'start', 'end', 'vector', 'force', 'ramp', 'ramp_time',
                                      't_start', 't_end'}
                if unknown:
                    raise ValueError(f'{name}: unknown keys {sorted(unknown)}')
                t0 = seg.get('start', seg.get('t_start'))
                t1 = seg.get('end', seg.get('t_end'))
                vec = seg.get('vector', seg.get('force'))
                ramp = seg.get('ramp_time', seg.get('ramp', default_ramp))
            else:
                seg = list(seg)
                if len(seg) not in (3, 4):
                    raise ValueError(f'{name} = {seg!r}: expected (t_start, t_end, vector[, ramp_time])')
                t0, t1, vec = seg[:3]
                ramp = seg[3] if len(seg) == 4 else default_ramp
            try:
                t0, t1 = float(t0), float(t1)
            except (TypeError, ValueError):
                raise ValueError(f'{name}: t_start and t_end must be numbers') from None
            if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
                raise ValueError(f'{name}: need finite t_start < t_end, got {t0}, {t1}')
            ramp = min(_nonneg(ramp, f'{name}.ramp_time'), 0.5 * (t1 - t0))
            segs.append((t0 + shift, t1 + shift, _vec3(vec, f'{name}.vector'), ramp))
        self.segments = segs

    def force(self, t, P=None, V=None):
        t = float(t)
        out = np.zeros(3)
        for t0, t1, vec, ramp in self.segments:
            if t0 <= t <= t1:
                if ramp > 0.0:
                    w = float(smoothstep((t - t0) / ramp) * smoothstep((t1 - t) / ramp))
                else:
                    w = 1.0 if t < t1 else 0.0
                out += w * vec
        return out

    def __repr__(self):
        return f'ScriptedForce({len(self.segments)} segments)'


class SpringDamperForce(ForceModel):
    """F = -K (P - anchor) - B V: a patient resisting displacement and speed (per-axis K, B)."""

    def __init__(self, anchor: Sequence[float], stiffness=0.0, damping=0.0, start_time: float = 0.0):
        self.anchor = _vec3(anchor, 'anchor')
        self.stiffness = np.broadcast_to(np.asarray(stiffness, dtype=float), (3,)).copy()
        self.damping = np.broadcast_to(np.asarray(damping, dtype=float), (3,)).copy()
        if np.any(~np.isfinite(self.stiffness)) or np.any(self.stiffness < 0):
            raise ValueError(f'stiffness = {stiffness!r}: expected numbers >= 0')
        if np.any(~np.isfinite(self.damping)) or np.any(self.damping < 0):
            raise ValueError(f'damping = {damping!r}: expected numbers >= 0')
        self.start_time = float(start_time)

    def force(self, t, P=None, V=None):
        if float(t) < self.start_time or P is None:
            return np.zeros(3)
        F = -self.stiffness * (np.asarray(P, dtype=float) - self.anchor)
        if V is not None:
            F = F - self.damping * np.asarray(V, dtype=float)
        return F


class SumForce(ForceModel):
    def __init__(self, models: Iterable[ForceModel]):
        self.models = list(models)

    def force(self, t, P=None, V=None):
        out = np.zeros(3)
        for m in self.models:
            out = out + m.force(t, P, V)
        return out

    def __repr__(self):
        return f'SumForce({self.models!r})'


_ALLOWED = {
    'none': set(),
    'constant': {'vector', 'force', 'start_time', 'ramp_time'},
    'scripted': {'segments', 'ramp_time', 'start_time'},
    'spring_damper': {'anchor', 'stiffness', 'damping', 'start_time'},
    'sum': {'terms'},
}


def make_patient(spec: Mapping[str, Any] | ForceModel | None) -> ForceModel:
    """A force model from a mapping {'type': ..., ...} (see the module docstring).

    'force' is accepted as an alias of 'vector' for 'constant'; None or
    {'type': 'none'} gives ZeroForce. Unknown types or keys raise ValueError.
    """
    if spec is None:
        return ZeroForce()
    if isinstance(spec, ForceModel):
        return spec
    if not isinstance(spec, Mapping):
        raise ValueError(f'patient: expected a mapping with a type, got {spec!r}')
    kind = str(spec.get('type', 'none')).strip().lower()
    if kind not in _ALLOWED:
        raise ValueError(f"patient type {kind!r}: expected one of {sorted(_ALLOWED)}")
    params = {k: v for k, v in spec.items() if k != 'type'}
    if kind == 'none':
        return ZeroForce()        # parameters of other types are irrelevant here
    unknown = set(params) - _ALLOWED[kind]
    if unknown:
        raise ValueError(f'patient type {kind!r}: unknown keys {sorted(unknown)} (allowed {sorted(_ALLOWED[kind])})')
    if kind == 'constant':
        if 'vector' in params and 'force' in params:
            raise ValueError("patient type 'constant': give 'vector' or 'force', not both")
        vec = params.pop('vector', params.pop('force', None))
        if vec is None:
            raise ValueError("patient type 'constant': missing 'vector'")
        return ConstantForce(vec, **params)
    if kind == 'scripted':
        if 'segments' not in params:
            raise ValueError("patient type 'scripted': missing 'segments'")
        return ScriptedForce(params['segments'], params.get('ramp_time', 0.1), params.get('start_time', 0.0))
    if kind == 'spring_damper':
        if 'anchor' not in params:
            raise ValueError("patient type 'spring_damper': missing 'anchor'")
        return SpringDamperForce(**params)
    terms = params.get('terms')
    if not isinstance(terms, (list, tuple)):
        raise ValueError("patient type 'sum': 'terms' must be a list of force specs")
    return SumForce([make_patient(t) for t in terms])


force_from_dict = make_patient
