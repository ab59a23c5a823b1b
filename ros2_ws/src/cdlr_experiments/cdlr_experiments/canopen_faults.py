"""The CANopen backend's fault table through the real graph (issue 21, docs/hardware.md): each fault.drive
injected into the driver over DDS, its named reason, the wall time from the injection to all four simulated
drums braked, and whether the supervisor stopped too.

    python -m cdlr_experiments.canopen_faults                                 # every fault, both timings
    python -m cdlr_experiments.canopen_faults --timing default --faults bus_off,master_stall --json out.json

Each run starts the e1_canopen.yaml session (E1 through four simulated CiA 402 drives on a virtual bus
in the driver's process, lockstep at 500 Hz) with the harness (cdlr_bringup.testing.GraphRun) in a
ROS_DOMAIN_ID of its own (cdlr_bag.domains) on the loopback-only transport, waits until the drums are
released and the simulated time reaches --fault-at, sets `fault.drive` (refuse_enable at start-up
instead), waits for the latched brake and the named reason on the driver's diagnostics, gives the drives'
own deadlines time to act, stops the graph and reads the driver's stats file: CanopenHardware.report()
times the injection, the last simulated drive's brake (cia402_sim.all_braked_since) and the master's
first fault on time.monotonic in the driver process.

The timings (TIMINGS): `lenient` is the session's (tpdo_wait 2 s, heartbeat 0.5 s, RPDO deadline 5 s),
`default` the bus's (cdlr_canopen.master.BusTiming: 10 ms, 60 ms, 50 ms) on the wall clock, without lockstep
(default_timing says why); the SDO timeout stays the session's 1 s in both (start-up on a shared machine;
no time here depends on it). The times to braked drums are those timeouts, not the bus's speed.

The table's rows, the overrides and the markdown are ROS-free (unit-tested in test_canopen_faults.py);
run_fault takes the graph factory (the `cdlr_graph` fixture in a test).
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import tempfile
import time
from dataclasses import dataclass

SESSION = 'e1_canopen.yaml'


@dataclass(frozen=True)
class DriveFault:
    reason: str                # the reason the driver names (brake reasons, faults_active)
    node: int = 2              # fault.drive_node (the master's faults: the value the reason shows is 0)
    at_startup: bool = False   # set at start-up (the drums never released), not at --fault-at
    doc: str = ''


FAULTS = {
    'heartbeat_stop': DriveFault('heartbeat_lost', doc="drive 2's heartbeat stops"),
    'over_current': DriveFault('over_current', doc='drive 2: EMCY 0x2310, FAULT'),
    'following_error': DriveFault('following_error', doc='drive 2: EMCY 0x8611, FAULT'),
    'pdo_stop': DriveFault('pdo_timeout', doc="drive 2's TPDOs stop"),
    'bus_off': DriveFault('bus_off', doc="the master's bus goes off: its sends fail, it hears nothing"),
    'master_stall': DriveFault('rpdo_timeout', doc='the driver thread hangs for 2 x rpdo_timeout once'),
    'refuse_enable': DriveFault('enable_refused', node=4, at_startup=True, doc='drive 4 never enables'),
}


def default_timing() -> dict:
    """The bus's default timeouts (cdlr_canopen.master.BusTiming) as the driver's canopen.* parameters, on the
    wall clock: in lockstep the bus waits with the graph (no RPDO while the driver waits for a command), and
    the graph's first periods outlast a 50 ms RPDO deadline (every drive faulted 0x8250 at t = 0), so the
    driver, the controller and the supervisor run free at 500 Hz as on a real robot."""
    from cdlr_canopen.master import BusTiming
    t = BusTiming()
    return {'cdlr_driver': {'canopen.tpdo_wait': t.tpdo_wait, 'canopen.heartbeat_timeout': t.heartbeat_timeout,
                            'canopen.rpdo_timeout': t.rpdo_timeout, 'clock_mode': 'wall', 'lockstep': False},
            'cdlr_fsmva': {'lockstep': False}, 'cdlr_safety_supervisor': {'lockstep': False}}


def lenient_timing() -> dict:
    """The session's own (lockstep, simulated time)."""
    return {'cdlr_driver': {}}


TIMINGS = {'lenient': lenient_timing, 'default': default_timing}    # name: the nodes' overrides


def driver_overrides(fault: str, timing: str | dict, stats_file: str) -> dict:
    """The nodes' parameters of one run: the driver runs until stopped, diagnostics at 50 Hz, its stats file,
    the timing (a TIMINGS name, or the driver's canopen.* values), and a start-up fault."""
    if fault not in FAULTS:
        raise ValueError(f'fault {fault!r}: one of {", ".join(FAULTS)}')
    spec = FAULTS[fault]
    overrides = TIMINGS[timing]() if isinstance(timing, str) else {'cdlr_driver': dict(timing)}
    overrides['cdlr_driver'].update({'duration': 0.0, 'diagnostics_rate': 50.0, 'stats_file': stats_file})
    if spec.at_startup:
        overrides['cdlr_driver'].update({'fault.drive_node': spec.node, 'fault.drive': fault})
    return overrides


def drive_deadline(driver_params: dict) -> float:
    """Wall s after the master's stop within which the drives' own deadlines (the consumer of the master's
    heartbeat, the RPDO deadline) have acted: the shorter of the two, a producer period, a margin."""
    return min(driver_params['canopen.heartbeat_timeout'], driver_params['canopen.rpdo_timeout']) + 0.3


def table_row(fault: str, timing: str, stats: dict, supervisor_stop: str = '', estop: bool = False) -> dict:
    """One row of the table from the driver's stats file (core.report() + 'hardware': CanopenHardware.report())."""
    spec = FAULTS[fault]
    injection = stats.get('hardware', {}).get('injection') or {}
    first = injection.get('first_fault') or {}
    braked_ms = injection.get('to_all_braked_ms')
    reasons = sorted(k for k in stats.get('brake', {}) if not k.startswith('awaiting_'))
    return {'fault': fault, 'timing': timing, 'reason': spec.reason, 'named': spec.reason in reasons,
            'driver_reasons': reasons, 'first_fault': first.get('reason'), 'first_fault_node': first.get('node'),
            'to_first_fault_ms': first.get('to_fault_ms'), 'to_all_braked_ms': braked_ms,
            'all_braked': braked_ms is not None,
            'braked_throughout': braked_ms is not None and braked_ms <= 0.0,
            'injected_sim_t': stats.get('counters', {}).get('fault_drive_sim_t'),
            'supervisor_stop': supervisor_stop, 'estop': bool(estop)}


def row_problems(row: dict) -> list[str]:
    """What is not as expected in a row ([] = the named reason, every drum braked after the injection;
    refuse_enable: braked throughout)."""
    problems = [] if row['named'] else [f"{row['reason']} not among the driver's reasons {row['driver_reasons']}"]
    if not row['all_braked']:
        problems.append('the simulated drums were not all braked')
    elif FAULTS[row['fault']].at_startup != row['braked_throughout']:
        problems.append(f"all braked {row['to_all_braked_ms']:.1f} ms after the injection")
    return problems


def markdown(rows: list[dict]) -> str:
    """The table as docs/hardware.md shows it."""
    def ms(v):
        return '-' if v is None else f'{v:.1f}'
    lines = ['| fault.drive | timing | reason named | first fault (node) | injection -> first fault (ms) | '
             'injection -> all drums braked (ms) | supervisor stop |', '| --- | --- | --- | --- | --- | --- | --- |']
    for r in rows:
        braked = 'braked throughout' if r['braked_throughout'] else ms(r['to_all_braked_ms'])
        named = r['reason'] if r['named'] else f"NOT {r['reason']} ({', '.join(r['driver_reasons']) or '-'})"
        first = '-' if r['first_fault'] is None else f"{r['first_fault']} ({r['first_fault_node']})"
        lines.append(f"| {r['fault']} | {r['timing']} | {named} | {first} | {ms(r['to_first_fault_ms'])} | "
                     f"{braked} | {r['supervisor_stop'] or ('e-stop' if r['estop'] else 'no')} |")
    return '\n'.join(lines)


# ---- through the graph ---------------------------------------------------------------------------------------
def run_fault(start, fault: str, timing: str | dict = 'lenient', *, stats_file: str, fault_at: float = 1.0,
              preset: str | None = 'ideal', timeout: float = 120.0) -> dict:
    """One fault through the graph. start(session, overrides, **kwargs) -> a started GraphRun (the
    `cdlr_graph` fixture, or graph_factory's). Returns the table row (table_row), with the driver's
    diagnostics values at the named reason under 'diagnostics'; the graph is stopped on return."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool

    import cdlr_common as rc
    from cdlr_bringup.testing import stamp_seconds

    from .fault_benchmark import _supervisor_stop, kv_of, set_driver_parameters  # the one copy of each

    spec = FAULTS[fault]
    if os.path.exists(stats_file):
        os.remove(stats_file)
    g = start(SESSION, driver_overrides(fault, timing, stats_file), preset=preset,
              topics={rc.ENCODERS: JointState, rc.TENSIONS: JointState, rc.DRIVER_DIAGNOSTICS: DiagnosticArray,
                      rc.SAFETY_DIAGNOSTICS: DiagnosticArray},
              latched_topics={rc.BRAKE: Bool, rc.ESTOP: Bool})
    params = g.params['cdlr_driver']['ros__parameters']
    if not spec.at_startup:
        g.await_message(rc.BRAKE, lambda m: m.data is False, timeout=timeout)       # released: the drives enabled
        # fault_at after the first sample (lockstep: simulated time from 0; wall clock: the stamps are wall time)
        t0 = stamp_seconds(g.await_message(rc.ENCODERS, timeout=timeout)) if not g.messages[rc.ENCODERS] else \
            stamp_seconds(g.messages[rc.ENCODERS][0])
        g.await_message(rc.ENCODERS, lambda m: stamp_seconds(m) - t0 >= fault_at, timeout=timeout)
        if g.messages[rc.BRAKE][-1].data:
            raise AssertionError(f'{fault}: braked before the injection\n{g.logs()}')
        set_driver_parameters(g, {'fault.drive_node': spec.node, 'fault.drive': fault})
    # the latched brake, then diagnostics naming the reason (value: the node; the master's faults: 0) and the fault
    node = 0 if fault == 'bus_off' else spec.node
    g.await_message(rc.BRAKE, lambda m: m.data is True, timeout=timeout)
    if fault == 'master_stall':           # the master hears each drive's EMCY 0x8250: whichever came first
        def named(m):
            return f'{spec.reason} (value ' in kv_of(m)['brake_reasons']
    else:
        def named(m):
            return f'{spec.reason} (value {node}' in kv_of(m)['brake_reasons']
    diag = kv_of(g.await_message(rc.DRIVER_DIAGNOSTICS, named, timeout=timeout))
    g.spin_for(drive_deadline(params))                   # the drives' own deadlines, which the master cannot see
    g.stop()                                             # the driver writes its stats file at shutdown
    if not os.path.exists(stats_file):
        raise AssertionError(f'{fault}: the driver wrote no stats file {stats_file}\n{g.logs()}')
    with open(stats_file, encoding='utf-8') as f:
        stats = json.load(f)
    estop = bool(g.messages[rc.ESTOP]) and g.messages[rc.ESTOP][-1].data
    row = table_row(fault, timing if isinstance(timing, str) else 'custom', stats,
                    _supervisor_stop(g.messages[rc.SAFETY_DIAGNOSTICS])['stop'], estop)
    row['diagnostics'] = diag
    return row


@contextlib.contextmanager
def graph_factory():
    """start(session, overrides, **kwargs) for run_fault outside pytest: a GraphRun in a domain reserved for
    it (cdlr_bag.domains, never the default one), stopped and the domain released on exit."""
    from cdlr_bringup.testing import GraphRun, allocate_domain_id, release_domain_id
    with contextlib.ExitStack() as stack:
        def start(session, overrides=None, **kwargs):
            domain = allocate_domain_id()
            stack.callback(release_domain_id, domain)
            return stack.enter_context(GraphRun(domain, session, overrides, **kwargs))
        yield start


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='python -m cdlr_experiments.canopen_faults', description=__doc__.split('\n')[0])
    ap.add_argument('--faults', default=','.join(FAULTS), help=f'comma-separated, of {", ".join(FAULTS)}')
    ap.add_argument('--timing', default='both', choices=(*TIMINGS, 'both'))
    ap.add_argument('--fault-at', type=float, default=1.0, help='simulated s of the injection')
    ap.add_argument('--preset', default='session', choices=('session', 'ideal', 'paper', 'realistic'),
                    help="true robot and patient; 'session' = e1_canopen.yaml's (paper)")
    ap.add_argument('--json', default='', help='write the rows here')
    ap.add_argument('--workdir', default=None)
    args = ap.parse_args(argv)
    names = [n for n in args.faults.split(',') if n]
    unknown = [n for n in names if n not in FAULTS]
    if unknown:
        print(f'unknown fault(s) {unknown}; known: {", ".join(FAULTS)}', file=sys.stderr)
        return 2
    timings = list(TIMINGS) if args.timing == 'both' else [args.timing]
    workdir = args.workdir or tempfile.mkdtemp(prefix='cdlr_canopen_faults_')
    os.makedirs(workdir, exist_ok=True)
    preset = None if args.preset == 'session' else args.preset
    rows = []
    for timing in timings:
        for name in names:
            started = time.monotonic()
            try:
                with graph_factory() as start:
                    row = run_fault(start, name, timing, stats_file=os.path.join(workdir, f'{timing}_{name}.json'),
                                    fault_at=args.fault_at, preset=preset)
                row['problems'] = row_problems(row)
            except AssertionError as exc:
                row = {'fault': name, 'timing': timing, 'error': str(exc)[:4000], 'problems': ['run failed']}
            row['wall_s'] = time.monotonic() - started
            row['load_average'] = os.getloadavg()
            rows.append(row)
            summary = {k: row.get(k) for k in ('reason', 'named', 'first_fault', 'to_all_braked_ms',
                                               'supervisor_stop', 'problems')}
            print(f'{timing} {name}: {json.dumps(summary)} ({row["wall_s"]:.0f} s, load {row["load_average"][0]:.1f})',
                  flush=True)
    print()
    print(markdown([r for r in rows if 'error' not in r]))
    for r in rows:
        if 'error' in r:
            print(f"\n{r['timing']} {r['fault']} failed:\n{r['error']}")
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, 'w', encoding='utf-8') as f:
            json.dump({'preset': args.preset, 'fault_at': args.fault_at, 'rows': rows}, f, indent=1)
    return 0 if not any(r['problems'] for r in rows) else 1


if __name__ == '__main__':
    raise SystemExit(main())
