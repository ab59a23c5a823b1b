"""ROS 2 glue shared by the CDLR nodes: topic names, QoS, parameters, main().

This is the only cdlr_sim module that imports rclpy; the model library itself
stays ROS-free.
"""
from __future__ import annotations

import math
import signal
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# ---- topic contract (README "Topics" is the truth; tests check it) ---------
NS = '/cdlr'
ENCODERS = NS + '/encoders'
TENSIONS = NS + '/tensions'
OPTICAL_POSITION = NS + '/optical_position'
TORQUE_COMMAND = NS + '/torque_command'          # Float64MultiArray, plain torques
MOTOR_COMMAND = NS + '/motor_command'            # JointState: effort ff, velocity ref, stamp
PATIENT_FORCE = NS + '/patient_force'
TRUE_POSITION = NS + '/sim/true_position'        # simulation truth, for analysis only
REFERENCE = NS + '/reference'
COMMANDED_POSITION = NS + '/commanded_position'
INTERACTION_FORCE = NS + '/interaction_force'
CONTROLLER_STATE = NS + '/controller_state'
SAFETY_INDEX = NS + '/safety/index'
SAFETY_DIAGNOSTICS = NS + '/safety/diagnostics'
SAFETY_RESET = NS + '/safety/reset'
ESTOP = NS + '/estop'
BRAKE = NS + '/driver/brake'
DRIVER_DIAGNOSTICS = NS + '/driver/diagnostics'
DRIVER_RESET = NS + '/driver/reset'
CLOCK = '/clock'

MOTOR_NAMES = ('motor_1', 'motor_2', 'motor_3', 'motor_4')
CABLE_NAMES = ('cable_1', 'cable_2', 'cable_3', 'cable_4')
BASE_FRAME = 'cdlr_base'

# Control-rate streams are reliable so that lockstep runs and recordings lose
# nothing; depth covers a few periods of scheduling hiccups.
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
# Real-time consumers of sensor streams keep only the newest sample.
LATEST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
# Latched state (e-stop, brake): late joiners get the current value.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATUS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)


class ParameterError(ValueError):
    """An invalid ROS parameter; the message names it."""


@dataclass(frozen=True)
class Param:
    """Declaration of one ROS parameter with its validation rule."""
    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: Sequence[str] | None = None
    dynamic: bool = False          # may change while running
    lo_open: bool = False

    def check(self, value: Any) -> Any:
        d = self.default
        if isinstance(d, bool):
            if not isinstance(value, bool):
                raise ParameterError(f"parameter '{self.name}' = {value!r}: expected true or false")
            return value
        if isinstance(d, (int, float)) and not isinstance(d, bool):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"parameter '{self.name}' = {value!r}: expected a number")
            if isinstance(d, int) and not isinstance(value, int):
                raise ParameterError(f"parameter '{self.name}' = {value!r}: expected an integer")
            v = float(value)
            if not math.isfinite(v) or (self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo))) \
                    or (self.hi is not None and v > self.hi):
                lo = '-inf' if self.lo is None else self.lo
                hi = 'inf' if self.hi is None else self.hi
                raise ParameterError(f"parameter '{self.name}' = {value!r}: out of range "
                                     f"{'(' if self.lo_open else '['}{lo}, {hi}]")
            return value if isinstance(d, int) else v
        if isinstance(d, str):
            if not isinstance(value, str):
                raise ParameterError(f"parameter '{self.name}' = {value!r}: expected a string")
            if self.choices is not None and value not in self.choices:
                raise ParameterError(f"parameter '{self.name}' = {value!r}: expected one of {list(self.choices)}")
            return value
        if isinstance(d, (list, tuple)):
            try:
                vals = [float(x) for x in value]
            except (TypeError, ValueError):
                raise ParameterError(f"parameter '{self.name}' = {value!r}: expected a list of numbers") from None
            if len(d) and len(vals) != len(d):
                raise ParameterError(f"parameter '{self.name}' = {value!r}: expected {len(d)} numbers")
            if not all(math.isfinite(x) for x in vals):
                raise ParameterError(f"parameter '{self.name}' = {value!r}: non-finite value")
            return vals
        return value

    def descriptor(self) -> ParameterDescriptor:
        desc = ParameterDescriptor(description=self.description, read_only=not self.dynamic)
        if isinstance(self.default, float) and self.lo is not None and self.hi is not None:
            desc.floating_point_range = [FloatingPointRange(from_value=float(self.lo), to_value=float(self.hi))]
        elif isinstance(self.default, int) and not isinstance(self.default, bool) \
                and self.lo is not None and self.hi is not None:
            desc.integer_range = [IntegerRange(from_value=int(self.lo), to_value=int(self.hi), step=1)]
        if self.choices:
            desc.additional_constraints = 'one of: ' + ', '.join(self.choices)
        return desc


ROBOT_PARAMS = [
    Param('robot_config', '', 'robot YAML file (empty: the packaged cdlr_sim/data/robot.yaml)'),
    Param('robot_overrides', '', "YAML mapping merged over the robot file, e.g. '{elastic_element: {group: A}}'"),
]


def load_robot_config(values: dict):
    """The robot configuration named by the robot_config/robot_overrides parameters.

    Every node loads it the same way, so the three agree; errors name the parameter.
    """
    import yaml

    from .config import ConfigError, load_config
    try:
        overrides = yaml.safe_load(values['robot_overrides']) if values['robot_overrides'] else None
    except yaml.YAMLError as exc:
        raise ParameterError(f"parameter 'robot_overrides': not valid YAML: {exc}") from None
    if overrides is not None and not isinstance(overrides, dict):
        raise ParameterError(f"parameter 'robot_overrides' = {values['robot_overrides']!r}: expected a mapping")
    try:
        return load_config(values['robot_config'] or None, overrides)
    except ConfigError as exc:
        name = 'robot_overrides' if overrides else 'robot_config'
        raise ParameterError(f"parameter '{name}': {exc}") from None


def patient_from_params(values: dict):
    """A cdlr_sim.patient force model from the patient_* parameters (driver and patient node)."""
    import yaml

    from .patient import make_patient
    kind = values['patient_type']
    spec = {'type': kind, 'start_time': values['patient_start_time']}
    if kind == 'constant':
        spec['force'] = values['patient_force']
    elif kind == 'scripted':
        try:
            spec['segments'] = yaml.safe_load(values['patient_segments']) or []
        except yaml.YAMLError as exc:
            raise ParameterError(f"parameter 'patient_segments': not valid YAML: {exc}") from None
    try:
        return make_patient(spec)
    except ValueError as exc:
        raise ParameterError(f"parameter '{'patient_segments' if kind == 'scripted' else 'patient_force'}': "
                             f'{exc}') from None


def declare_parameters(node, params: Iterable[Param]) -> dict[str, Any]:
    """Declare and validate parameters; returns name -> validated value.

    Raises ParameterError naming the first invalid parameter.
    """
    values = {}
    for p in params:
        default = list(p.default) if isinstance(p.default, tuple) else p.default
        # Range/read-only checks are ours (clearer messages), so declare plainly.
        desc = ParameterDescriptor(description=p.description, dynamic_typing=True)
        value = node.declare_parameter(p.name, default, desc).value
        if isinstance(p.default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        values[p.name] = p.check(value)
    return values


def install_parameter_guard(node, params: Iterable[Param],
                            on_change: Callable[[dict[str, Any]], None] | None = None) -> None:
    """Refuse run-time changes of static or invalid parameters with a message naming them.

    on_change receives the validated changes of dynamic parameters; it may
    raise ParameterError (or ValueError) to refuse the whole set.
    """
    table = {p.name: p for p in params}

    def callback(changes) -> SetParametersResult:
        accepted = {}
        for change in changes:
            spec = table.get(change.name)
            if spec is None:
                if change.name == 'use_sim_time':
                    continue
                return SetParametersResult(successful=False, reason=f"unknown parameter '{change.name}'")
            if not spec.dynamic:
                return SetParametersResult(successful=False,
                                           reason=f"parameter '{change.name}' cannot change while running")
            try:
                value = change.value
                if isinstance(spec.default, float) and isinstance(value, int) and not isinstance(value, bool):
                    value = float(value)
                accepted[change.name] = spec.check(value)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        if on_change is not None and accepted:
            try:
                on_change(accepted)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(callback)


def stamp_to_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int, stamp) -> Any:
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)
    return stamp


def all_finite(values) -> bool:
    return all(math.isfinite(v) for v in values)


def make_executor(context=None):
    """The executor the nodes spin: rclpy's C++ EventsExecutor where available.

    Measured here: a DDS ping-pong round trip between two Python processes
    took ~0.12 ms with EventsExecutor and ~0.77 ms with SingleThreadedExecutor,
    which decides how fast a lockstep run can go. CDLR_EXECUTOR=single forces
    the classic executor.
    """
    import os
    kind = os.environ.get('CDLR_EXECUTOR', 'events')
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=context) if context is not None else EventsExecutor()
        except ImportError:
            pass
    return rclpy.executors.SingleThreadedExecutor(context=context)


def joint_state_shape_ok(msg, names, *fields: str) -> bool:
    """Names exactly as documented and every listed field one value per joint."""
    return list(msg.name) == list(names) and all(len(getattr(msg, f)) == len(names) for f in fields)


def tracker_point(msg):
    """(t_meas, P) of an optical-tracker message, or None if its frame or values are invalid."""
    v = (msg.point.x, msg.point.y, msg.point.z)
    if msg.header.frame_id != BASE_FRAME or not all_finite(v):
        return None
    import numpy as np
    return stamp_to_ns(msg.header.stamp) * 1e-9, np.array(v)


def run_node(program: str, make_node: Callable[[], Any], argv: list[str] | None = None,
             executor_factory: Callable[[], Any] | None = None) -> int:
    """Standard main(): init, build the node, spin, shut down cleanly.

    SIGINT/SIGTERM end the spin and the process exits 0; an invalid parameter
    prints one line naming it and exits 2 before anything is published.
    """
    argv = sys.argv if argv is None else argv
    try:
        rclpy.init(args=argv, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    except Exception as exc:          # e.g. an unparsable --ros-args -p override
        print(f'{program}: invalid ROS arguments: {exc}', file=sys.stderr)
        return 2
    stop = {'flag': False}

    def on_signal(signum, frame):
        stop['flag'] = True
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = None
    code = 0
    try:
        node = make_node()
        executor = executor_factory() if executor_factory else make_executor()
        executor.add_node(node)
        should_stop = lambda: stop['flag'] or not rclpy.ok()  # noqa: E731
        if hasattr(node, 'spin'):
            node.spin(executor, should_stop)      # nodes with their own real-time loop
        else:
            while not should_stop():
                executor.spin_once(timeout_sec=0.05)
    except ParameterError as exc:
        print(f'{program}: {exc}', file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


class RateLoop:
    """Absolute-deadline periodic loop: sleep most of the period, spin the rest.

    Plain timers in rclpy drift and jitter by milliseconds; this keeps the
    phase and reports late wake-ups.
    """

    def __init__(self, period: float, spin_margin: float = 0.0003):
        self.period = period
        self.spin_margin = spin_margin
        self.next = time.perf_counter() + period
        self.missed = 0

    def wait(self) -> float:
        """Block until the next deadline; returns the wake-up lateness (s)."""
        remaining = self.next - time.perf_counter()
        if remaining > self.spin_margin:
            time.sleep(remaining - self.spin_margin)
        while time.perf_counter() < self.next:
            pass
        late = time.perf_counter() - self.next
        self.next += self.period
        if late > self.period:
            self.missed += 1
            self.next = time.perf_counter() + self.period   # re-phase after an overrun
        return late


class StampSync:
    """Pairs the latest message of two streams that carry the same stamp.

    Exact pairing keeps lockstep runs deterministic (the same encoder sample is
    always combined with the same tension sample). With exact=False the
    primary stream is combined with the latest secondary message instead, for
    a secondary stream published at a lower rate.
    """

    def __init__(self, callback: Callable[[Any, Any], None], exact: bool = True):
        self.callback = callback
        self.exact = exact
        self.primary = None
        self.secondary = None

    def push_primary(self, msg) -> None:
        self.primary = msg
        self._try()

    def push_secondary(self, msg) -> None:
        self.secondary = msg
        if self.exact:
            self._try()

    def _try(self) -> None:
        a, b = self.primary, self.secondary
        if a is None or b is None:
            return
        if self.exact and stamp_to_ns(a.header.stamp) != stamp_to_ns(b.header.stamp):
            return
        self.primary = None
        self.callback(a, b)
