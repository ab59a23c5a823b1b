"""Machine-wide ROS_DOMAIN_ID reservations for tests and tools that start ROS graphs side by side.

Each DDS test, benchmark, soak or experiment run takes a domain of its own, so
graphs never see each other. It lives in cdlr_bag (which depends on no other
package of the project) so that the bag tests and cdlr_bringup's test harness
share one reservation scheme.
"""
from __future__ import annotations

import itertools
import os
import stat

_counter = itertools.count()
# Fast DDS maps domain ids to ports; 1..100 are safe on Linux with default port ranges.
_DOMAIN_BASE = int(os.environ.get('CDLR_TEST_DOMAIN_BASE', '0'))


# One directory for every process and every user of the machine: not tempfile.gettempdir(), which
# follows TMPDIR (a shell, a pytest run or a systemd unit with its own TMPDIR would see no one else's
# reservations). Sticky and world-writable like /tmp, so a colleague's account can add lock files.
_DOMAIN_LOCK_DIR = os.environ.get('CDLR_DOMAIN_LOCK_DIR', '/tmp/cdlr_ros_domains')
_DIR_MODE = 0o1777
_HELD_MAX = 8                 # reservations one process keeps; the oldest is released beyond that
_held: dict[int, int] = {}    # domain id -> locked file descriptor, oldest first


def allocate_domain_id() -> int:
    """Reserve a ROS_DOMAIN_ID that no other process on this machine holds.

    The reservation is an flock on a file per id (released by release_domain_id,
    or by the kernel when this process ends, so a crash leaves nothing stale):
    a test run, a soak and a benchmark started side by side never share a
    graph. One process keeps at most _HELD_MAX ids; the oldest is released when
    it asks for more (every user here runs its graphs one or two at a time).
    """
    _ensure_lock_dir()
    unopenable = 0
    for _ in range(100):
        cand = 1 + (_DOMAIN_BASE + os.getpid() * 13 + next(_counter)) % 100
        if cand in _held:
            continue
        try:
            fd = _try_lock(cand)
        except PermissionError:
            unopenable += 1         # never used unlocked: the next candidate
            continue
        if fd is None:
            continue
        _held[cand] = fd
        while len(_held) > _HELD_MAX:
            release_domain_id(next(iter(_held)))
        return cand
    hint = (f'; {unopenable} of them could not be opened by this user: make the directory sticky and '
            f'world-writable (chmod 1777 {_DOMAIN_LOCK_DIR}) or set CDLR_DOMAIN_LOCK_DIR') if unopenable else ''
    raise RuntimeError(f'no free ROS_DOMAIN_ID in 1..100: every one is reserved by another process '
                       f'(lock files in {_DOMAIN_LOCK_DIR}){hint}')


def lock_path(domain_id: int) -> str:
    """The lock file of one domain id (an flock on it is the reservation)."""
    return os.path.join(_DOMAIN_LOCK_DIR, f'{domain_id}.lock')


def _ensure_lock_dir() -> None:
    os.makedirs(_DOMAIN_LOCK_DIR, exist_ok=True)
    st = os.stat(_DOMAIN_LOCK_DIR)
    if st.st_uid == os.geteuid() and stat.S_IMODE(st.st_mode) != _DIR_MODE:
        os.chmod(_DOMAIN_LOCK_DIR, _DIR_MODE)      # makedirs' mode is masked by the umask


def _try_lock(domain_id: int) -> int | None:
    """An fd holding the id's flock, or None if another process holds it.

    Read-only: flock needs no write access, so a lock file another user created (mode 0644) serves
    everyone."""
    import fcntl
    fd = os.open(lock_path(domain_id), os.O_CREAT | os.O_RDONLY, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def reservation_fd(domain_id) -> int | None:
    """The open lock file of a domain id this process holds, or None.

    A child process started with it open (Popen's pass_fds) holds the reservation too: flock belongs to
    the open file, so the id stays reserved until the last of them closes it. A graph whose launcher
    or test process was killed keeps its domain as long as any of its nodes lives on.
    """
    try:
        return _held.get(int(domain_id))
    except (TypeError, ValueError):
        return None


def release_domain_id(domain_id: int) -> None:
    """Give a reserved domain id back (no-op if this process does not hold it)."""
    fd = _held.pop(domain_id, None)
    if fd is not None:
        os.close(fd)
