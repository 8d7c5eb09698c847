"""A ROS 2 domain of its own for a set of processes on one machine (demos, benches, tests).

Several runs on one machine (two ``make test`` side by side, a demo beside a bench) must not
hear each other over DDS. :func:`private_domain_id` hands out a ``ROS_DOMAIN_ID`` that no
other process of this machine holds: it takes an exclusive ``flock`` on
``<tmp>/hybrid_robot_dynamics-domain-<id>.lock`` and keeps it for the life of the process
(the kernel drops it when the process ends, also on SIGKILL). Children inherit the id through
the environment, not the lock: the process that allocated it must outlive them, as a test
session or a demo does. Lock files are opened without following links and never written.

Ids 1..232 are used: Fast DDS derives its ports from the id and refuses ids above 232; 0 is the
default domain every other ROS 2 process on the machine is in. No rclpy here.
"""

from __future__ import annotations

import errno
import fcntl
import os
import tempfile

DOMAIN_IDS = range(1, 233)
"""The ids handed out (Fast DDS: at most 232; 0 is everybody's default)."""

_held: dict[int, int] = {}


def _try_lock(domain: int) -> bool:
    path = os.path.join(tempfile.gettempdir(), f'hybrid_robot_dynamics-domain-{domain}.lock')
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
    except OSError:  # a link, another user's file, no space: not ours to use
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as err:
        os.close(fd)
        if err.errno in (errno.EWOULDBLOCK, errno.EACCES):
            return False
        raise
    _held[domain] = fd
    return True


def private_domain_id() -> int:
    """A ``ROS_DOMAIN_ID`` held by this process alone among the processes on this machine
    that use this function; the same id on every call in one process. Raises
    :class:`RuntimeError` when all 232 are taken."""
    if _held:
        return next(iter(_held))
    start = os.getpid() % len(DOMAIN_IDS)
    for k in range(len(DOMAIN_IDS)):
        domain = DOMAIN_IDS[(start + k) % len(DOMAIN_IDS)]
        if _try_lock(domain):
            return domain
    raise RuntimeError(f'no free ROS_DOMAIN_ID among {DOMAIN_IDS.start}..'
                       f'{DOMAIN_IDS.stop - 1}: every lock file in {tempfile.gettempdir()} '
                       'is held')


def isolate(env: dict[str, str] | None = None, keep_user_domain: bool = False
            ) -> dict[str, str]:
    """``env`` (default: this process's own ``os.environ``), updated in place and returned,
    with a private ``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.

    ``keep_user_domain``: a ``ROS_DOMAIN_ID`` already set is kept (a user who runs a demo in a
    domain of their choice); tests and benches always take a private one.
    """
    target = os.environ if env is None else env
    if not (keep_user_domain and target.get('ROS_DOMAIN_ID')):
        target['ROS_DOMAIN_ID'] = str(private_domain_id())
        target['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        target.pop('ROS_LOCALHOST_ONLY', None)
    return target
