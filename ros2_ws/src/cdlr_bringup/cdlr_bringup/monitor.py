"""What a session did, seen over DDS: tracking error, S_index range, stops, mode switches.

SessionMonitor subscribes in a background thread and builds the summary the
launcher prints; `ros2 run cdlr_bringup monitor` runs it alone (the launch
file starts it beside the nodes) and prints the summary when it is stopped.
"""
from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from typing import Callable

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rclpy.context import Context
from std_msgs.msg import Bool, Float64

import cdlr_common as rc
from cdlr_common import fastcdr
from cdlr_model.metrics import count_switches, error_stats

from .session import LaunchError


class SessionMonitor:
    """Collects what the summary needs, over DDS, in a background thread."""

    def __init__(self, domain_id: int | None = None):
        # its own context and no rclpy signal handler: Ctrl-C is the launcher's to handle
        self.context = Context()
        kwargs = {} if domain_id is None else {'domain_id': domain_id}
        rclpy.init(args=['--ros-args', '--disable-external-lib-logs'], context=self.context,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO, **kwargs)
        self.rc = rc
        self.node = rclpy.create_node('cdlr_session_monitor', context=self.context)
        self.executor = rc.make_executor(context=self.context)
        self.executor.add_node(self.node)
        self.truth, self.reference, self.commanded = {}, {}, {}
        self.index = []
        self.estop_events, self.brake_events = [], []
        self.stop_reason = ''
        self.supervisor_missed = 0          # lockstep samples the supervisor never evaluated (its diagnostics)
        self.modes = []
        self.admittance = []
        self.driver_diag = {}
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        q = QoSProfile(depth=20000, reliability=ReliabilityPolicy.RELIABLE)   # never drop a sample
        self._deep_qos = q
        self._truth_subscription = None      # subscribe_truth(): the lockstep driver waits for it
        n = self.node
        # the summary's 1 kHz sample streams as CDR bytes read by the project's codec, not as rclpy messages:
        # ~1 s less CPU per main job on the two cores the graph needs
        self._streams = {   # (wait_for_publishers: matched before the driver steps)
            rc.REFERENCE: self._point_stream(rc.REFERENCE, self.reference),
            rc.COMMANDED_POSITION: self._point_stream(rc.COMMANDED_POSITION, self.commanded),
            rc.SAFETY_INDEX: fastcdr.subscribe(n, Float64, rc.SAFETY_INDEX, fastcdr.decode_float64,
                                               self.index.append, q)}
        n.create_subscription(Bool, rc.ESTOP, lambda m: self.estop_events.append((time.monotonic(), m.data)),
                              rc.LATCHED_QOS)
        n.create_subscription(Bool, rc.BRAKE, lambda m: self.brake_events.append((time.monotonic(), m.data)),
                              rc.LATCHED_QOS)
        n.create_subscription(DiagnosticArray, rc.SAFETY_DIAGNOSTICS, self._safety_diag, rc.STATUS_QOS)
        n.create_subscription(DiagnosticArray, rc.CONTROLLER_STATE, self._controller_state, rc.STATUS_QOS)
        n.create_subscription(DiagnosticArray, rc.DRIVER_DIAGNOSTICS, self._driver_diag, rc.STATUS_QOS)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def subscribe_truth(self) -> None:
        """Subscribe to the simulation truth (idempotent). A lockstep driver steps only once its truth has
        its subscribers (min_truth_subscribers), so the launcher calls this once the monitor sees the
        publishers the summary pairs it with (wait_for_publishers): no sample is stepped before the monitor
        can pair it, whether the driver is a process of its own or composed with the controller."""
        if self._truth_subscription is None:
            self._truth_subscription = self._point_stream(self.rc.TRUE_POSITION, self.truth)

    def received(self) -> int:
        """How many samples the summary's streams have brought so far."""
        return len(self.truth) + len(self.reference) + len(self.commanded) + len(self.index)

    def wait_quiet(self, quiet: float, longest: float) -> None:
        """Return once no sample has arrived for `quiet` s (the graph's last ones are in), `longest` s at most."""
        end = time.monotonic() + longest
        seen, since = self.received(), time.monotonic()
        while time.monotonic() < end:
            time.sleep(0.01)
            n = self.received()
            if n != seen:
                seen, since = n, time.monotonic()
            elif time.monotonic() - since >= quiet:
                return

    def _point_stream(self, topic: str, store: dict):
        def keep(m):
            store[self.rc.stamp_to_ns(m.header.stamp)] = (m.point.x, m.point.y, m.point.z)
        return fastcdr.subscribe(self.node, PointStamped, topic, fastcdr.decode_point_stamped, keep, self._deep_qos)

    def _safety_diag(self, m):
        for i in range(len(m.status)):
            kv = rc.key_values(m, i)
            missed = kv.get('samples_missed', '')
            if missed.isdigit() and missed != '0':
                self.supervisor_missed = int(missed)
            if kv.get('estop') == 'true' and not self.stop_reason:
                self.stop_reason = (f"{kv.get('stop_condition')} (value {kv.get('stop_value')}, "
                                    f"t={kv.get('stop_time')} s) {kv.get('stop_detail', '')}").strip()

    def _controller_state(self, m):
        for i in range(len(m.status)):
            kv = rc.key_values(m, i)
            t = self.rc.stamp_to_ns(m.header.stamp) * 1e-9
            if 'mode' in kv:
                self.modes.append((t, kv['mode']))
            try:
                self.admittance.append((t, float(kv.get('M_d_x', 'nan')), float(kv.get('B_d_x', 'nan')),
                                        float(kv.get('K_d_x', 'nan')), float(kv.get('S_index_used', 'nan'))))
            except ValueError:
                pass

    def _driver_diag(self, m):
        if m.status:
            self.driver_diag = rc.key_values(m)

    def _spin(self):
        while not self._stop.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:   # noqa: BLE001 - context shut down under us: stop monitoring
                if not self.context.ok():
                    return
                raise

    def close(self):
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()

    def wait_for_publishers(self, nodes, timeout: float, check: Callable[[], None] = lambda: None) -> None:
        """Before the driver starts stepping, see the publishers the summary needs.

        `check` is called while waiting and may raise (e.g. a node exited): the wait ends with it.
        """
        want = ([self.rc.REFERENCE, self.rc.COMMANDED_POSITION] if 'controller' in nodes else []) + \
            ([self.rc.SAFETY_INDEX] if 'supervisor' in nodes else [])
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            check()
            # matched to this monitor's own subscriptions, not only discovered (it waited 0.2 s after that)
            if all(self._streams[t].get_publisher_count() > 0 for t in want):
                return
            time.sleep(0.01)
        missing = [t for t in want if self._streams[t].get_publisher_count() == 0]
        raise LaunchError(f'publishers of {missing} did not appear within {timeout:.0f} s')

    def wait_for_recorder(self, record_argv, node_names, timeout: float,
                          check: Callable[[], None] = lambda: None) -> None:
        """Until the recorder of `record_argv` (its command line) subscribes to every topic it selects that
        a node of `node_names` publishes, the driver's among them.

        For composed nodes: their topics appear at once, and the recorder subscribes as its discovery polls
        find them (every 0.1 s); the lockstep driver waits only for its own streams' subscribers. Called
        before the monitor's truth subscription, which the driver also waits for."""
        from cdlr_bag.record_cli import selection
        topic_filter, recorder = selection(record_argv)
        names = set(node_names)
        deadline = time.monotonic() + timeout
        pending = ['(the driver\'s streams)']
        while time.monotonic() < deadline:
            check()
            pending = [] if self.node.count_publishers(self.rc.ENCODERS) else ['(the driver\'s streams)']
            for topic, types in self.node.get_topic_names_and_types():
                if not (topic_filter.take(topic, types) and
                        any(i.node_name in names for i in self.node.get_publishers_info_by_topic(topic))):
                    continue
                if not any(i.node_name == recorder for i in self.node.get_subscriptions_info_by_topic(topic)):
                    pending.append(topic)
            if not pending:
                return
            time.sleep(0.02)
        raise LaunchError(f'the recorder did not subscribe to {pending} within {timeout:.0f} s')

    def save_series(self, path: str) -> None:
        """The collected time series as a NumPy .npz (t in s, positions in m)."""
        stamps = sorted(set(self.truth) & set(self.reference))
        adm = np.array(self.admittance) if self.admittance else np.zeros((0, 5))
        np.savez(path, t=np.array(stamps) * 1e-9,
                 true_position=np.array([self.truth[s] for s in stamps]).reshape(-1, 3),
                 reference=np.array([self.reference[s] for s in stamps]).reshape(-1, 3),
                 commanded=np.array([self.commanded.get(s, (np.nan,) * 3) for s in stamps]).reshape(-1, 3),
                 s_index=np.array(self.index), mode_t=np.array([t for t, _ in self.modes]),
                 mode=np.array([m for _, m in self.modes]), admittance_t=adm[:, 0], M_d=adm[:, 1],
                 B_d=adm[:, 2], K_d=adm[:, 3], S_used=adm[:, 4])

    def summary(self) -> dict:
        stamps = sorted(set(self.truth) & set(self.reference))
        out = {'samples': len(stamps)}
        if stamps:
            P = np.array([self.truth[s] for s in stamps])
            Xd = np.array([self.reference[s] for s in stamps])
            out['tracking_vs_reference'] = error_stats(P, Xd).as_mm()
            cs = [s for s in stamps if s in self.commanded]
            if cs:
                out['tracking_vs_commanded'] = error_stats(
                    np.array([self.truth[s] for s in cs]), np.array([self.commanded[s] for s in cs])).as_mm()
            out['sim_time_s'] = (stamps[-1] - stamps[0]) * 1e-9
        if self.index:
            idx = np.array(self.index)
            out['s_index'] = {'min': float(np.min(idx)), 'mean': float(np.mean(idx)),
                              'max': float(np.max(idx)), 'n': len(idx)}
        if self.supervisor_missed:
            out['supervisor_samples_missed'] = self.supervisor_missed
        out['estop'] = any(v for _, v in self.estop_events)
        out['brake'] = any(v for _, v in self.brake_events)
        out['stop_reason'] = self.stop_reason or self.driver_diag.get('brake_reasons', '')
        if self.modes:
            out['mode_switches'] = count_switches([m for _, m in self.modes])
            switch_times = [t for (t, a), (_, b) in zip(self.modes, self.modes[1:]) if a != b]
            out['mode_switch_times_s'] = switch_times[:10]
        if self.admittance:
            a = np.array(self.admittance)
            out['admittance_range'] = {k: [float(np.nanmin(a[:, i])), float(np.nanmax(a[:, i]))]
                                       for i, k in ((1, 'M_d'), (2, 'B_d'), (3, 'K_d'))}
        out['driver'] = {k: v for k, v in self.driver_diag.items()
                         if k.startswith(('rejected_', 'steps', 'sim_time'))}
        return out


def print_summary(s: dict, out=sys.stdout) -> None:
    p = lambda *a: print(*a, file=out)  # noqa: E731
    p('=== CDLR session summary ===')
    p(f"samples: {s.get('samples', 0)}   simulated time: {s.get('sim_time_s', 0.0):.3f} s")
    for key, title in (('tracking_vs_reference', 'true position vs desired X_d'),
                       ('tracking_vs_commanded', 'true position vs commanded X_c')):
        t = s.get(key)
        if t:
            p(f"{title}: RMSE {t['rmse_mm']:.3f} mm, mean {t['mean_mm']:.3f} mm, max {t['max_mm']:.3f} mm "
              f"(x/y/z mean {t['x_mean_mm']:.3f}/{t['y_mean_mm']:.3f}/{t['z_mean_mm']:.3f} mm)")
    si = s.get('s_index')
    if si:
        p(f"S_index: min {si['min']:.4f}, mean {si['mean']:.4f}, max {si['max']:.4f} ({si['n']} samples)")
    if s.get('supervisor_samples_missed'):
        p(f"WARNING: the supervisor never evaluated {s['supervisor_samples_missed']} sensor samples "
          f"(its log says why)")
    if 'mode_switches' in s:
        times = s.get('mode_switch_times_s', [])
        at = f" at t = {', '.join(f'{t:.2f}' for t in times)} s" if times else ''
        more = ' (the first 10)' if s['mode_switches'] > len(times) and times else ''
        p(f"training-mode switches: {s['mode_switches']}{at}{more}")
    if 'admittance_range' in s:
        a = s['admittance_range']
        p(f"admittance (x axis): M_d {a['M_d'][0]:.4g}..{a['M_d'][1]:.4g} kg, B_d {a['B_d'][0]:.4g}..{a['B_d'][1]:.4g}"
          f" N s/m, K_d {a['K_d'][0]:.4g}..{a['K_d'][1]:.4g} N/m")
    p(f"e-stop: {'YES' if s.get('estop') else 'no'}   brake: {'YES' if s.get('brake') else 'no'}"
      + (f"   reason: {s['stop_reason']}" if s.get('stop_reason') and (s.get('estop') or s.get('brake')) else ''))


def write_summary(summary: dict, path: str) -> None:
    with open(path, 'w', encoding='utf-8') as f:
        json.dump(summary, f, indent=1)


def main(argv=None) -> int:
    """`ros2 run cdlr_bringup monitor`: collect until SIGINT/SIGTERM, then print the summary."""
    ap = argparse.ArgumentParser(prog='monitor', description=main.__doc__)
    ap.add_argument('--summary-json', help='also write the summary as JSON here')
    args, _ = ap.parse_known_args(argv)          # tolerate --ros-args from launch
    from cdlr_bag.signals import StopFlag, stop_on_signals
    stop = StopFlag()           # lock-free: set from the signal handler (an Event's lock can deadlock it)
    stop_on_signals(stop)
    monitor = SessionMonitor()
    monitor.subscribe_truth()          # started by launch beside the nodes: nothing to wait for here
    try:
        while not stop.wait(0.1):
            pass
    finally:
        summary = monitor.summary()
        monitor.close()
    print_summary(summary)
    if args.summary_json:
        write_summary(summary, args.summary_json)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
