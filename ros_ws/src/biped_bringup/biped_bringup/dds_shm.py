"""Fast DDS's shared memory of a process that ended without tearing DDS down.

Fast DDS's shared-memory transport gives each participant (one per node process here) a
segment in ``/dev/shm``, ``fastrtps_<16 hex digits>`` (0.55 MB here), and a lock file,
``<segment>_el``, that its process holds locked (flock) as long as it lives. A clean shutdown
removes both. A process killed (SIGKILL, or any signal it does not handle) or one that leaves
by ``os._exit`` leaves both behind, in memory, until the machine restarts: Fast DDS never
collects them (its ``fastdds shm clean`` removes every unlocked segment of the machine).

So the launcher notes each node's segments while the node lives (``own_segments``) and, once
the node has ended, removes those whose lock nobody holds (``remove_dead``); a node that leaves
by ``os._exit`` removes its own first (``remove_own``). The listening ports' segments
(``fastrtps_port<N>``, 52 kB each, one per domain and participant index) are left alone:
Fast DDS keeps those after a clean shutdown too, for the next participant on that port.
"""
from __future__ import annotations

import fcntl
import os
import re
from pathlib import Path

SHM_DIR = Path("/dev/shm")
SEGMENT_LOCK = re.compile(r"fastrtps_[0-9a-f]{16}_el")


def own_segments(pid: int | str = "self", shm_dir: Path = SHM_DIR) -> list[str]:
    """The names of the participant segments process ``pid`` holds: the segments whose lock
    file is among its open files (a process opens no other participant's lock file). []
    for a process that has ended or that this one may not inspect."""
    fds = Path("/proc") / str(pid) / "fd"
    try:
        entries = os.listdir(fds)
    except OSError:
        return []
    names = set()
    for fd in entries:
        try:
            target = Path(os.readlink(fds / fd))
        except OSError:
            continue
        if target.parent == shm_dir and SEGMENT_LOCK.fullmatch(target.name):
            names.add(target.name[:-len("_el")])
    return sorted(names)


def _held(lock: Path) -> bool:
    """Whether a live process holds ``lock`` (the owner's flock; False if it is gone)."""
    try:
        fd = os.open(lock, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)
    return False


def _remove(name: str, shm_dir: Path) -> bool:
    gone = False
    for path in (shm_dir / name, shm_dir / f"{name}_el"):
        try:
            path.unlink()
            gone = True
        except OSError:             # removed already (a clean shutdown), or not ours to remove
            pass
    return gone


def remove_dead(names, shm_dir: Path = SHM_DIR) -> list[str]:
    """Remove the segments among ``names`` whose owner has ended (their lock is free); the
    names of those removed. A segment whose owner lives, or that is gone, is left alone."""
    return [n for n in names if not _held(shm_dir / f"{n}_el") and _remove(n, shm_dir)]


def remove_own(shm_dir: Path = SHM_DIR) -> list[str]:
    """Remove this process's own segments, just before it leaves without tearing DDS down
    (its mappings stay valid until it exits); the names of those removed."""
    return [n for n in own_segments("self", shm_dir) if _remove(n, shm_dir)]
