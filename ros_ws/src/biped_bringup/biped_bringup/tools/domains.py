"""ROS domains (and loop CPUs) for runs on one machine: a free one for each launcher, held
while it runs.

Two runs on one ROS domain see each other's messages. A launcher given no domain takes a
free one: each domain is claimed by an exclusive lock on a file in a folder every user
shares, held as long as the launcher runs (the kernel releases it when the process ends,
however it ends). A launcher given a domain that another launcher holds refuses to start.
The CPU a run's 1 kHz loop is pinned to is claimed the same way (``claim_cpu``), so that
two runs at once pin their loops to different CPUs.
"""
from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

from biped_core.errors import InputError

LOCK_DIR = Path(tempfile.gettempdir()) / "biped-ros-domains"
MAX_DOMAIN = 232        # the largest ROS_DOMAIN_ID on Linux (the port formula's limit)
AUTO_DOMAINS = range(1, 102)    # the domains ROS 2 recommends (0 is everyone's default)


def check_domain(domain: int) -> int:
    if not 0 <= int(domain) <= MAX_DOMAIN:
        raise InputError(f"ROS_DOMAIN_ID must be an integer in [0, {MAX_DOMAIN}], got {domain}")
    return int(domain)


class DomainLock:
    """A claimed domain (or CPU: ``domain`` is then its number); the claim ends with
    ``release()`` (which removes the lock file) or with the process (the kernel releases the
    lock; the file of a killed launcher stays, unlocked, and the next launch takes it)."""

    def __init__(self, domain: int, fd: int | None, path: Path | None = None):
        self.domain, self._fd, self.path = domain, fd, path

    def release(self) -> None:
        if self._fd is not None:
            if self.path is not None:
                try:
                    self.path.unlink()              # while locked: no one else holds it
                except OSError:
                    pass
            os.close(self._fd)
            self._fd = None


def _try_lock(domain: int, kind: str = "domain") -> DomainLock | None:
    try:
        if not LOCK_DIR.is_dir():
            LOCK_DIR.mkdir(exist_ok=True)
            os.chmod(LOCK_DIR, 0o1777)          # every user's launchers share it
        path = LOCK_DIR / f"{kind}-{domain}.lock"
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:
        return DomainLock(domain, None)         # no place for locks: claim without one
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    try:
        same = os.stat(path).st_ino == os.fstat(fd).st_ino
    except OSError:
        same = False
    if not same:            # its holder removed it between our open and our lock: again
        os.close(fd)
        return _try_lock(domain, kind)
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode())
    return DomainLock(domain, fd, path)


def claim(domain: int | None) -> DomainLock:
    """Claim ``domain``, or a free one if None; InputError if it is held by another run."""
    if domain is not None:
        lock = _try_lock(check_domain(domain))
        if lock is None:
            raise InputError(f"ROS_DOMAIN_ID={domain} is in use by another biped-ros run on "
                             f"this machine; choose another, or leave it unset to get a free "
                             f"one")
        return lock
    start = os.getpid() % len(AUTO_DOMAINS)
    for i in range(len(AUTO_DOMAINS)):
        d = AUTO_DOMAINS[(start + i) % len(AUTO_DOMAINS)]
        lock = _try_lock(d)
        if lock is not None:
            return lock
    raise InputError(f"every ROS domain in {AUTO_DOMAINS.start}..{AUTO_DOMAINS.stop - 1} is in "
                     f"use by another biped-ros run on this machine")


def max_frequency(cpu: int) -> int:
    """The CPU's highest clock [kHz] as the kernel reports it (cpufreq), 0 where it does
    not (a virtual machine): on a machine of fast and efficient cores the latter are the
    slower and usually the higher-numbered."""
    try:
        return int(Path(f"/sys/devices/system/cpu/cpu{cpu}/cpufreq/cpuinfo_max_freq")
                   .read_text())
    except (OSError, ValueError):
        return 0


def claim_cpu(cpus) -> DomainLock | None:
    """Claim one of ``cpus`` that no other run's loop holds: the fastest (``max_frequency``),
    and of those the highest-numbered (the lowest ones are where a machine's other work
    tends to go); None if every one is held."""
    for cpu in sorted(cpus, key=lambda c: (-max_frequency(c), -c)):
        lock = _try_lock(cpu, "cpu")
        if lock is not None:
            return lock
    return None
