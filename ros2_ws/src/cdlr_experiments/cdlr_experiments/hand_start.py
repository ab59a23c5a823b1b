"""The graph started by hand: `python -m cdlr_experiments.hand_start [-n 10] [--cycle 14.6] [--json FILE]`.

What a clinician does on a real robot: three `ros2 run`s (driver, supervisor,
fsmva) with their default parameters - wall clock, 1 kHz, the E1
flexion-extension - in any order, seconds apart, and later a `ros2 topic echo`
attached to the running graph. Each try here starts the three executables in
a random order with random delays (up to `--max-delay`, 2 s), waits for the
driver to release the drums (each peer's first valid message arms its
watchdog; until then the drums are held, which is not a stop), attaches an
echo process (a new DDS participant subscribing to the encoders, rc.ENCODERS,
as `ros2 topic echo` does) half-way through, and passes when the controller's
reference has run the whole `--cycle` (its t_ref on rc.CONTROLLER_STATE)
with no stop: no e-stop, no driver brake, every node still running.

The tries run one after another, each in its own ROS domain; the summary and
every try's outcome go to the JSON file. test_hand_start.py runs a short
version of the same function in CI.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field

ECHO = r'''
import sys, rclpy
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
rclpy.init()
node = rclpy.create_node('cdlr_topic_echo')
count = [0]
def cb(msg):
    count[0] += 1
    print(msg.header.stamp.sec, msg.header.stamp.nanosec, list(msg.position), flush=False)
node.create_subscription(JointState, sys.argv[1], cb, 10)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
    pass
print('echo received', count[0], file=sys.stderr)
'''


@dataclass
class HandStartResult:
    order: list
    delays_s: list
    released_after_s: float | None = None      # from the first start to the drums released
    t_ref_reached: float = 0.0                 # the controller's reference time at the end
    echo_started_at_t_ref: float | None = None
    stop: str = ''                             # the first stop seen ('' = none)
    exit_codes: dict = field(default_factory=dict)
    wall_s: float = 0.0
    ok: bool = False
    logs: str = ''
    driver_timing: dict = field(default_factory=dict)   # the driver's longest period, stall, heartbeat waits


def _kv(msg) -> dict:
    return {v.key: v.value for v in msg.status[0].values} if msg.status else {}


def run_hand_start(domain_id: int, seed: int, cycle: float = 14.6, max_delay: float = 2.0, echo: bool = True,
                   params: dict | None = None, release_timeout: float = 60.0) -> HandStartResult:
    """One try (see the module docstring); params: {node key: {param: value}} on top of the defaults."""
    from cdlr_bringup.testing import probe_node

    rng = random.Random(seed)
    order = rng.sample(['driver', 'supervisor', 'controller'], 3)
    delays = [round(rng.uniform(0.0, max_delay), 3) for _ in order]
    res = HandStartResult(order=order, delays_s=delays)
    try_ = _HandStartTry(domain_id, res, tempfile.mkdtemp(prefix='cdlr_hand_start_'))
    with probe_node(domain_id, 'cdlr_hand_start_probe') as probe:
        try_.watch(probe)
        try:
            try_.start_nodes(probe, order, delays, params)
            if try_.wait_for_release(probe, release_timeout):
                try_.run_cycle(probe, cycle, echo)
            try_.check_nodes_alive()
        finally:
            try_.stop_processes()
    res.driver_timing = _driver_timing(os.path.join(try_.workdir, 'driver_stats.json'))
    res.t_ref_reached = try_.state['t_ref']
    res.stop = try_.state['stop']
    res.wall_s = time.monotonic() - try_.t0
    res.ok = not res.stop and res.t_ref_reached >= cycle and all(c == 0 for c in res.exit_codes.values())
    if not res.ok:
        res.logs = '\n'.join(f'--- {k} ---\n{p.output()[-3000:]}' for k, p in try_.procs.items())
    return res


class _HandStartTry:
    """One try's processes and what the probe sees of them: reference time, brake, e-stop, the first stop."""

    def __init__(self, domain_id: int, res: HandStartResult, workdir: str):
        self.domain_id, self.res, self.workdir = domain_id, res, workdir
        self.state = {'t_ref': 0.0, 'brake': False, 'estop': False, 'driver_running': False, 'stop': ''}
        self.procs: dict = {}
        self.echo_proc = None
        self.t0 = time.monotonic()

    # ---- the probe's subscriptions
    def watch(self, probe) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import Bool

        import cdlr_common as rc
        probe.create_subscription(Bool, rc.BRAKE, self._on_brake, rc.LATCHED_QOS)
        probe.create_subscription(Bool, rc.ESTOP, self._on_estop, rc.LATCHED_QOS)
        probe.create_subscription(DiagnosticArray, rc.CONTROLLER_STATE, self._on_controller, rc.STATUS_QOS)
        probe.create_subscription(DiagnosticArray, rc.DRIVER_DIAGNOSTICS, self._on_driver, rc.STATUS_QOS)

    def _on_brake(self, m):
        self.state['brake'] = m.data
        if m.data and not self.state['stop']:
            self.state['stop'] = 'driver brake'

    def _on_estop(self, m):
        self.state['estop'] = m.data
        if m.data and not self.state['stop']:
            self.state['stop'] = 'e-stop'

    def _on_controller(self, m):
        kv = _kv(m)
        if 't_ref' in kv:
            self.state['t_ref'] = float(kv['t_ref'])

    def _on_driver(self, m):
        state = self.state
        kv = _kv(m)
        running = kv.get('brake') == 'false'
        if running and not state['driver_running']:
            self.res.released_after_s = time.monotonic() - self.t0
        if state['driver_running'] and not running and not state['stop']:
            state['stop'] = 'driver: ' + kv.get('brake_reasons', '?')
        state['driver_running'] = state['driver_running'] or running
        state['driver_reasons'] = kv.get('brake_reasons', '')

    # ---- the steps of a try
    def start_nodes(self, probe, order, delays, params) -> None:
        """The three `ros2 run`s in the drawn order, each after its delay, with their default parameters."""
        from cdlr_bringup.nodes import NODES
        from cdlr_bringup.testing import NodeProcess, spin_for
        for key, delay in zip(order, delays):
            spin_for(probe, delay)
            spec = NODES[key]
            node_params = dict((params or {}).get(key) or {})
            if key == 'driver':     # its timing report, written at exit (no effect on the run)
                node_params.setdefault('stats_file', os.path.join(self.workdir, 'driver_stats.json'))
            self.procs[key] = NodeProcess(spec.package, spec.executable, self.domain_id, workdir=self.workdir,
                                          name=key, params=node_params or None, node_name=spec.node_name)

    def alive(self) -> bool:
        return all(p.alive() for p in self.procs.values())

    def running(self) -> bool:
        return not self.state['stop'] and self.alive()

    def wait_for_release(self, probe, timeout: float) -> bool:
        """Wait for the driver to release the drums; False (and the stop says why) if it does not."""
        from cdlr_bringup.testing import spin_until
        state = self.state
        spin_until(probe, lambda: state['driver_running'] or state['stop'] or not self.alive(), timeout)
        if not state['driver_running']:
            state['stop'] = state['stop'] or f"drums not released within {timeout} s " \
                f"({state.get('driver_reasons', 'no driver diagnostics')})"
        return state['driver_running']

    def run_cycle(self, probe, cycle: float, echo: bool) -> None:
        """Run the reference's cycle; half-way through, a tool (the echo) attaches to the running graph."""
        import cdlr_common as rc
        from cdlr_bringup.processes import ChildProcess
        from cdlr_bringup.testing import ros_env, spin_for, spin_until
        state = self.state
        if echo and spin_until(probe, lambda: not self.running() or state['t_ref'] >= cycle / 2, 3 * cycle + 30):
            if self.running():
                self.res.echo_started_at_t_ref = state['t_ref']
                self.echo_proc = ChildProcess('echo', [sys.executable, '-c', ECHO, rc.ENCODERS],
                                              env=ros_env(self.domain_id),
                                              log_path=os.path.join(self.workdir, 'echo.log'))
        spin_until(probe, lambda: not self.running() or state['t_ref'] >= cycle, 3 * cycle + 30)
        spin_for(probe, 0.2)

    def check_nodes_alive(self) -> None:
        if not self.state['stop'] and not self.alive():
            self.state['stop'] = 'a node exited: ' + '; '.join(p.describe_exit() for p in self.procs.values()
                                                               if not p.alive())

    def stop_processes(self) -> None:
        """The echo, then the nodes in reverse start order; their exit codes go to the result."""
        if self.echo_proc is not None:
            self.echo_proc.stop()
        for key in reversed(list(self.procs)):
            self.res.exit_codes[key] = self.procs[key].stop()


def _driver_timing(path: str) -> dict:
    """The driver's own view of the try: its longest stall and what the heartbeat and command watchdogs saw
    (ms; a response = how long the oldest unanswered sample had waited when the answer came)."""
    try:
        with open(path, encoding='utf-8') as f:
            stats = json.load(f)
    except (OSError, ValueError):
        return {}
    out = {}
    for name in ('period_ms', 'own_stall_ms', 'heartbeat_gap_ms', 'heartbeat_response_ms', 'command_gap_ms',
                 'command_response_ms'):
        if name in stats:
            out[f'{name[:-3]}_max_ms'] = round(stats[name]['max'], 2)
            out[f'{name[:-3]}_n'] = stats[name]['n']
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('-n', '--tries', type=int, default=10)
    ap.add_argument('--cycle', type=float, default=14.6, help="reference seconds to run (E1's cycle: 14.6)")
    ap.add_argument('--max-delay', type=float, default=2.0)
    ap.add_argument('--seed', type=int, default=0, help='seed of the first try (then +1 each)')
    ap.add_argument('--no-echo', action='store_true')
    ap.add_argument('--params', default='', help='JSON {node key (driver, supervisor, controller): {param: value}} '
                    "instead of the defaults, e.g. '{\"driver\": {\"realtime.priority\": 80}}'")
    ap.add_argument('--json', default='results/hand_start.json')
    args = ap.parse_args(argv)
    from cdlr_bringup.testing import allocate_domain_id
    runs = []
    for k in range(args.tries):
        load = os.getloadavg()
        r = run_hand_start(allocate_domain_id(), args.seed + k, args.cycle, args.max_delay, not args.no_echo,
                           params=json.loads(args.params) if args.params else None)
        runs.append({**asdict(r), 'load_avg_before': list(load)})
        print(f"try {k + 1}: {'OK' if r.ok else 'FAILED'}: order {r.order}, delays {r.delays_s} s, released after "
              f"{r.released_after_s and round(r.released_after_s, 2)} s, t_ref {r.t_ref_reached:.2f} s, echo at "
              f"{r.echo_started_at_t_ref}, stop {r.stop or '-'}, exit {r.exit_codes}, load {load[0]:.1f}, "
              f"driver {r.driver_timing}", flush=True)
        if not r.ok:
            print(r.logs[-4000:])
    ok = sum(r['ok'] for r in runs)
    print(f'{ok} of {len(runs)} tries ran the {args.cycle:g} s cycle with no stop')
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, 'w', encoding='utf-8') as f:
            json.dump({'tries': len(runs), 'ok': ok, 'cycle_s': args.cycle, 'cpus': os.cpu_count(),
                       'params': json.loads(args.params) if args.params else {},
                       'runs': [{k: v for k, v in r.items() if k != 'logs'} for r in runs]}, f, indent=1)
    return 0 if ok == len(runs) else 1


if __name__ == '__main__':
    raise SystemExit(main())
