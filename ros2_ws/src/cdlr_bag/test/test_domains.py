"""ROS_DOMAIN_ID reservations are machine-wide: a test run, a soak and a benchmark side by side
never share a DDS graph (a foreign supervisor's e-stop once braked a soak that way)."""
import json
import os
import subprocess
import sys

import pytest

from cdlr_bag import domains
from cdlr_bag.domains import allocate_domain_id, release_domain_id

# the child processes inherit this environment (PYTHONPATH of the sourced workspace)
CHILD = """
import json
from cdlr_bag.domains import allocate_domain_id
print(json.dumps([allocate_domain_id() for _ in range({n})]))
"""


def _other_process_ids(n):
    out = subprocess.run([sys.executable, '-c', CHILD.format(n=n)], capture_output=True,
                         text=True, timeout=60, check=True)
    return set(json.loads(out.stdout))


def test_another_process_never_gets_a_reserved_id():
    mine = {allocate_domain_id() for _ in range(5)}
    assert len(mine) == 5 and all(1 <= d <= 100 for d in mine)
    try:
        theirs = _other_process_ids(60)
        assert len(theirs) == 60
        assert not mine & theirs
    finally:
        for d in mine:
            release_domain_id(d)


LOCK_ONE = """
import fcntl, os
from cdlr_bag import domains
fd = os.open(domains.lock_path({d}), os.O_CREAT | os.O_RDONLY)
try:
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    print('free')
except OSError:
    print('held')
"""


def _state_seen_by_another_process(d, env=None):
    out = subprocess.run([sys.executable, '-c', LOCK_ONE.format(d=d)], capture_output=True,
                         text=True, timeout=60, check=True, env=env)
    return out.stdout.strip()


def test_a_released_id_is_free_again():
    d = allocate_domain_id()
    assert _state_seen_by_another_process(d) == 'held'
    release_domain_id(d)
    release_domain_id(d)            # twice: harmless
    assert _state_seen_by_another_process(d) == 'free'


def test_a_process_with_its_own_tmpdir_sees_the_same_reservations(tmp_path):
    """The lock directory does not follow TMPDIR (a pytest run, a systemd unit or a shell may set it)."""
    d = allocate_domain_id()
    try:
        assert _state_seen_by_another_process(d, env={**os.environ, 'TMPDIR': str(tmp_path)}) == 'held'
    finally:
        release_domain_id(d)


@pytest.mark.skipif(not hasattr(os, 'geteuid') or os.geteuid() != 0, reason='needs root to act as a second user')
def test_a_second_user_takes_ids_beside_the_first_one_and_never_a_held_one():
    """A colleague's account on the same machine: lock files root created (0644) serve it read-only,
    and it never gets an id root holds. Forked (not exec'd), because the interpreter may live where
    the other user cannot read."""
    mine = {allocate_domain_id() for _ in range(3)}
    assert oct(os.stat(domains._DOMAIN_LOCK_DIR).st_mode & 0o7777) == oct(0o1777)
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:                                      # the child: nobody
        try:
            os.setgid(65534)
            os.setuid(65534)
            domains._held.clear()                     # the parent's fds are not this user's reservations
            out = json.dumps([allocate_domain_id() for _ in range(60)])
        except BaseException as e:                    # reported to the parent, never raised in a fork
            out = json.dumps(f'{type(e).__name__}: {e}')
        os.write(w, out.encode())
        os._exit(0)
    os.close(w)
    try:
        data = b''
        while chunk := os.read(r, 65536):
            data += chunk
        os.waitpid(pid, 0)
        theirs = json.loads(data)
        assert isinstance(theirs, list), theirs
        assert len(set(theirs)) == 60 and not mine & set(theirs)
    finally:
        os.close(r)
        for d in mine:
            release_domain_id(d)
