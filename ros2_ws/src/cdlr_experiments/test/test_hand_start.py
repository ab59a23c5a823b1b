"""The graph started by hand with default parameters runs without a spurious stop (issue 13).

Driver, supervisor and fsmva as three separate `ros2 run`-style processes with
their defaults (wall clock, 1 kHz, E1), started in random order with random
delays up to 2 s, a topic echo attached half-way: the reference must run its
cycle with no stop. CI runs a 4 s cycle twice (two start orders); the full
14.6 s cycle, 10 tries, is `python -m cdlr_experiments.hand_start -n 10`
(docs/realtime.md reports it).

The shared 2-core VM this runs on stalls a process now and then (0.1-0.3 s
from the host, 333 ms in the middleware when a peer joins, seconds after a
peer is killed: docs/realtime.md), and beside another test worker more often;
a stall beyond the 0.5 s watchdogs is a stop the machine causes, not the
start-up. A start-up defect (an order that
brakes, a reference that runs while the drums are held) fails every try, so a
case passes when one of up to three tries runs clean; every try's outcome is
printed.
"""
import pytest

from cdlr_experiments.hand_start import run_hand_start

pytestmark = [pytest.mark.integration, pytest.mark.timeout(180)]


# seed 4: driver, supervisor, controller; seed 5: controller, supervisor, driver
@pytest.mark.parametrize('seed', [4, 5])
def test_hand_started_graph_runs_without_a_spurious_stop(seed, domain_id):
    tries = []
    for _ in range(3):
        r = run_hand_start(domain_id, seed, cycle=4.0, max_delay=2.0, echo=True)
        summary = (f'order {r.order}, delays {r.delays_s} s, released after {r.released_after_s} s, '
                   f't_ref {r.t_ref_reached:.2f} s, echo at t_ref {r.echo_started_at_t_ref}, stop {r.stop!r}, '
                   f'exit codes {r.exit_codes}')
        print(summary)
        tries.append((r, summary))
        if r.ok:
            break
    r, summary = tries[-1]
    assert r.ok, '\n'.join(s for _, s in tries) + f'\n{r.logs}'
    assert r.echo_started_at_t_ref is not None, summary
