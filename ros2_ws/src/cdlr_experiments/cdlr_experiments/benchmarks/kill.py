"""Dead peer to brake, wall clock: `python -m cdlr_experiments.benchmarks.kill [-n 20] [--watchdog S] [--hogs 2]`.

Each try starts the graph in wall mode (1 kHz, E1 with variable admittance, the cuff moving), waits
until the drums are released and the loop has run `--warm` s, SIGKILLs the controller (fsmva) or the
supervisor, and reads the driver's own wall-clock mark of its first stop (its stats file) against the
instant of the kill: the brake latency, with the driver's reason and the supervisor's stop. A brake
before the kill is a spurious stop and is counted as such. One graph per try, victims alternating.

Beside the wall time, the plant's: the control periods the driver applied from the victim's last message
(its last command or heartbeat) to the first braked period (the stats file's brake episode). The plant
advances one period per applied period, so this is how long the limb ran without the dead peer; a
stall of the driver itself lengthens the wall time, not this.

--watchdog S sets the driver's command_timeout and heartbeat_timeout and the supervisor's
sensor_timeout and controller_timeout (default: the nodes' own defaults, 0.5 s).

--transport shm|udp-loopback chooses the transport of the probe and every node (cdlr_bag.transport; default:
$CDLR_TRANSPORT, else udp-loopback, the project's default: UDPv4 on 127.0.0.1 only, no shared memory).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import sys
import tempfile
import time

import numpy as np

VICTIMS = {'fsmva': 'controller', 'supervisor': 'supervisor'}
# the driver's record of each victim's last message (DriverCore.brake_episodes)
LAST_MESSAGE_STEP = {'fsmva': 'last_command_step', 'supervisor': 'last_heartbeat_step'}


def use_transport(name: str | None) -> None:
    """Set the transport for this process (the probe) and every node it starts (before any rclpy init)."""
    from cdlr_bag import transport
    transport.apply(os.environ, name)          # testing.ros_env copies it into every node's environment


def overrides(watchdog: float | None, stats_file: str) -> dict:
    """Wall clock at 1 kHz, every node on wall time; the watchdogs at `watchdog` s (None: the defaults)."""
    ov = {'cdlr_driver': {'clock_mode': 'wall', 'stats_file': stats_file},
          'cdlr_fsmva': {'lockstep': False, 'use_sim_time': False},
          'cdlr_safety_supervisor': {'use_sim_time': False, 'sync_mode': 'latest', 'lockstep': False}}
    if watchdog is not None:
        ov['cdlr_driver'].update(command_timeout=watchdog, heartbeat_timeout=watchdog)
        ov['cdlr_safety_supervisor'].update(sensor_timeout=watchdog, controller_timeout=watchdog)
    return ov


def one_kill(victim: str, domain_id: int, workdir: str, watchdog: float | None, warm: float) -> dict:
    """One graph, one SIGKILL of `victim` (a VICTIMS key); the driver's and the supervisor's stops."""
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import Bool

    import cdlr_common as rc
    from cdlr_bringup.testing import GraphRun
    stats_file = os.path.join(workdir, f'stats_{time.monotonic_ns()}.json')
    out = {'victim': victim, 'spurious': None, 'latency_ms': None, 'periods': None, 'not_armed': False}
    topics = {rc.SAFETY_DIAGNOSTICS: DiagnosticArray, rc.DRIVER_DIAGNOSTICS: DiagnosticArray}
    with GraphRun(domain_id, 'e1_variable.yaml', overrides(watchdog, stats_file), topics=topics,
                  latched_topics={rc.BRAKE: Bool}) as g:
        def braked():
            return bool(g.messages[rc.BRAKE]) and g.messages[rc.BRAKE][-1].data

        def armed():
            # no start-up hold left: both peers' first messages reached the driver (its watchdogs are armed;
            # /cdlr/driver/brake reads false during the awaiting_* holds too, which are not stops)
            m = g.messages[rc.DRIVER_DIAGNOSTICS]
            return bool(m) and {v.key: v.value for v in m[-1].status[0].values}.get('brake') == 'false'
        released = g.spin_until(armed, 60)
        g.spin_for(warm)
        if not released:
            out['not_armed'] = True            # not a stop and not a kill: left out of every figure
        elif braked() or any(m.data for m in g.messages[rc.BRAKE]):
            out['spurious'] = 'braked before the kill'
        t_kill_ns = time.time_ns()
        g.procs[VICTIMS[victim]].proc.send_signal(signal.SIGKILL)
        g.spin_until(braked, 10)
        g.spin_for(0.3)
        sup = _supervisor_stop(g.messages[rc.SAFETY_DIAGNOSTICS])
    with open(stats_file, encoding='utf-8') as f:
        stats = json.load(f)
    marks = stats.get('marks', {})
    stops = {k: v for k, v in stats.get('brake', {}).items() if not k.startswith('awaiting_')}
    first = min(stops, key=lambda k: marks.get(f'brake_{k}_wall_ns', 1 << 62), default='')
    if 'brake_wall_ns' in marks and out['spurious'] is None and not out['not_armed']:
        out['latency_ms'] = (marks['brake_wall_ns'] - t_kill_ns) * 1e-6
        out['periods'] = periods_without_peer(stats.get('brake_episodes', []), victim, t_kill_ns)
    out.update(reason=first, reasons=sorted(stops), supervisor_stop=sup['stop'],
               supervisor_ms=(sup['wall_ns'] - t_kill_ns) * 1e-6 if sup['wall_ns'] else None,
               own_stall_max_ms=stats.get('own_stall_ms', {}).get('max', 0.0),
               command_response_max_ms=stats.get('command_response_ms', {}).get('max'),
               heartbeat_response_max_ms=stats.get('heartbeat_response_ms', {}).get('max'))
    return out


def periods_without_peer(episodes: list[dict], victim: str, t_kill_ns: int) -> int | None:
    """Control periods applied from the victim's last message to the first braked period of the first
    stop after the kill (None: no such stop, or a driver that does not record the steps)."""
    for e in episodes:
        if e['latch_wall_ns'] >= t_kill_ns and not e['reason'].startswith('awaiting_'):
            if e.get('applied_step') is None or e.get(LAST_MESSAGE_STEP[victim]) is None:
                return None
            return e['applied_step'] - e[LAST_MESSAGE_STEP[victim]]
    return None


def _supervisor_stop(diagnostics) -> dict:
    for m in diagnostics:
        kv = {v.key: v.value for v in m.status[0].values}
        if kv.get('stop_condition'):
            return {'stop': kv['stop_condition'], 'wall_ns': int(kv.get('stop_wall_ns') or 0) or None}
    return {'stop': '', 'wall_ns': None}


def summarize(results: list[dict]) -> dict:
    """Per victim: latency p50/p99/max (ms), spurious stops, the reasons."""
    out = {}
    for victim in VICTIMS:
        rs = [r for r in results if r['victim'] == victim and not r.get('not_armed')]
        lat = np.array([r['latency_ms'] for r in rs if r['latency_ms'] is not None])
        out[victim] = {'kills': len(rs), 'spurious': sum(1 for r in rs if r['spurious']),
                       'measured': len(lat),
                       'reasons': sorted({r['reason'] for r in rs}),
                       'supervisor_stops': sorted({r['supervisor_stop'] for r in rs})}
        if len(lat):
            out[victim].update(p50_ms=float(np.percentile(lat, 50)), p99_ms=float(np.percentile(lat, 99)),
                               max_ms=float(lat.max()), min_ms=float(lat.min()))
        periods = np.array([r['periods'] for r in rs if r.get('periods') is not None])
        if len(periods):
            out[victim].update(periods_p50=float(np.percentile(periods, 50)),
                               periods_p99=float(np.percentile(periods, 99)), periods_max=int(periods.max()))
        sup = [r['supervisor_ms'] for r in rs if r['supervisor_ms'] is not None and not r['spurious']]
        if sup:
            out[victim]['supervisor_p50_ms'] = float(statistics.median(sup))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('-n', type=int, default=20, help='kills of each victim')
    ap.add_argument('--victims', default='fsmva,supervisor')
    ap.add_argument('--watchdog', type=float, default=None, help='every watchdog timeout (s); default: the nodes\'')
    ap.add_argument('--transport', choices=('shm', 'udp-loopback'), default=None,
                    help='default: $CDLR_TRANSPORT, else udp-loopback')
    ap.add_argument('--warm', type=float, default=2.0, help='wall s of running before the kill')
    ap.add_argument('--hogs', type=int, default=0,
                    help='CPU hogs (one `while True: pass` process each, normal priority) beside the graphs: the '
                         '"loaded" condition; 2 on this machine is one per core')
    ap.add_argument('--json', default=None)
    args = ap.parse_args(argv)
    from .graph import cpu_hogs
    with cpu_hogs(args.hogs):
        results = _kills(args)
    summary = summarize(results)
    report = {'watchdog_s': args.watchdog, 'transport': os.environ['CDLR_TRANSPORT'], 'hogs': args.hogs,
              'load1': os.getloadavg()[0], 'summary': summary, 'runs': results}
    print(json.dumps(summary, indent=1))
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, 'w', encoding='utf-8') as f:
            json.dump(report, f, indent=1)
    return 0


def _kills(args) -> list[dict]:
    use_transport(args.transport)
    from cdlr_bag.domains import allocate_domain_id, release_domain_id
    victims = args.victims.split(',')
    results = []
    workdir = tempfile.mkdtemp(prefix='cdlr_kill_')
    for k in range(args.n * len(victims)):
        victim = victims[k % len(victims)]
        domain = allocate_domain_id()
        try:
            r = one_kill(victim, domain, workdir, args.watchdog, args.warm)
        finally:
            release_domain_id(domain)
        results.append(r)
        latency = '-' if r['latency_ms'] is None else f"{r['latency_ms']:.1f}"
        periods = '' if r.get('periods') is None else f" ({r['periods']} periods)"
        print(f"{k + 1:3d} {victim:10s} brake {latency} ms{periods} {r['reason'] or '-'}; "
              f"supervisor {r['supervisor_stop'] or '-'}"
              f"{' SPURIOUS ' + str(r['spurious']) if r['spurious'] else ''}; own stall max "
              f"{r['own_stall_max_ms']:.1f} ms", flush=True)
    return results


if __name__ == '__main__':
    sys.exit(main())
