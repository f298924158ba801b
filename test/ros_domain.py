"""ROS domain ids for the DDS tests, allocated so that no two live processes share one.

Two pytest workers, two suites on one host or a suite beside a running node must not hear
each other. ``pid % N`` in small windows collides (two processes whose pids differ by N), so an
id is taken by an exclusive ``flock`` on a lock file per id and held until the process exits:
the kernel releases it when the process dies, however it dies, so no id leaks. Fast DDS builds
its ports from the domain id and refuses ids above 232; 0 is the default domain of every other
ROS program on the host and is never handed out.
"""
from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

FIRST, LAST = 1, 232   # Fast DDS: 7400 + 250 * domain + ... must stay below 65536
LOCK_DIR = Path(os.environ.get('PLOW_SLIP_DOMAIN_LOCKS',
                               Path(tempfile.gettempdir()) / 'plow_slip_ros_domains'))
_held: dict[str, tuple[int, int]] = {}   # key -> (domain id, open lock file descriptor)


def allocate(key: str) -> int:
    """A domain id for ``key`` (a test file's name), the same for every call in this process.

    The id is locked for the life of the process. Raises RuntimeError if all are taken.
    """
    if key in _held:
        return _held[key][0]
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    start = FIRST + (os.getpid() * 7 + len(_held) * 13) % (LAST - FIRST + 1)
    for i in range(LAST - FIRST + 1):
        domain = FIRST + (start - FIRST + i) % (LAST - FIRST + 1)
        fd = os.open(LOCK_DIR / f'{domain}.lock', os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _held[key] = (domain, fd)
        return domain
    raise RuntimeError(f'no free ROS domain id in {FIRST}-{LAST} (locks in {LOCK_DIR})')


def environment(key: str, **extra: str) -> dict[str, str]:
    """``os.environ`` with ``ROS_DOMAIN_ID`` of ``key`` and discovery on localhost only."""
    return dict(os.environ, ROS_DOMAIN_ID=str(allocate(key)),
                ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', **extra)
