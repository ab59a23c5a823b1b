"""The graph started by hand with default parameters runs without a spurious stop (issue 13).

Driver, supervisor and fsmva as three separate `ros2 run`-style processes with
their defaults (wall clock, 1 kHz, E1), started in random order with random
delays up to 2 s, a topic echo attached half-way: the reference must run its
cycle with no stop. CI runs a 4 s cycle twice (two start orders); the full
14.6 s cycle, 10 tries, is `python -m cdlr_experiments.hand_start -n 10`
(docs/realtime.md reports it).

One try per case, no retry: a spurious stop is what a user starting the
nodes by hand would meet, so the test fails on it. Since the loopback-only
transport the stalls that made the earlier 0.5 s watchdogs stop (the middleware's
333 ms when a peer joins, docs/realtime.md) are gone, and 10 of 10 tries of the
full cycle run clean with the 40 ms watchdogs (docs/realtime.md, hand start).
"""
import pytest

from cdlr_experiments.hand_start import run_hand_start

pytestmark = [pytest.mark.integration, pytest.mark.timeout(180)]


# seed 4: driver, supervisor, controller; seed 5: controller, supervisor, driver
@pytest.mark.parametrize('seed', [4, 5])
def test_hand_started_graph_runs_without_a_spurious_stop(seed, domain_id):
    r = run_hand_start(domain_id, seed, cycle=4.0, max_delay=2.0, echo=True)
    summary = (f'order {r.order}, delays {r.delays_s} s, released after {r.released_after_s} s, '
               f't_ref {r.t_ref_reached:.2f} s, echo at t_ref {r.echo_started_at_t_ref}, stop {r.stop!r}, '
               f'exit codes {r.exit_codes}, driver timing {r.driver_timing}')
    print(summary)
    assert r.ok, f'{summary}\n{r.logs}'
    assert r.echo_started_at_t_ref is not None, summary
