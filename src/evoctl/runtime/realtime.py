"""Real-time treatment from the operating system: scheduling class, CPU, memory locking, GC.

The control loop's thread asks for ``SCHED_FIFO`` at a priority (1-99) with
``SCHED_RESET_ON_FORK`` (a child it starts does not inherit the priority and cannot starve it),
is pinned to one CPU (the last the process may use), and locks its memory (``mlockall``, on
fault where the kernel offers it, so that locking does not fault in every mapped page at once).
The collector is frozen and suspended by the run itself (:mod:`evoctl.runtime.run`). Workers
(the learner process, the recorder) go the other way: :func:`make_background` puts the calling
process or thread at ``SCHED_IDLE`` on the CPUs the loop does not use.

Each step is tried on its own. What the OS refuses is collected as a :class:`Refusal` with
the fix, and the run goes on with what it got; :class:`RTStatus` (``rt`` in meta.json and
summary.json) records it.

References
----------
sched(7) (SCHED_FIFO, SCHED_IDLE, SCHED_RESET_ON_FORK); mlockall(2) (MCL_ONFAULT, Linux 4.4);
ros-controls realtime_tools ``realtime_helpers.cpp`` (configure_sched_fifo, lock_memory,
set_thread_affinity); ROS 2 "Real-time programming" demo (0 page faults).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import os
from dataclasses import asdict, dataclass, field
from typing import Any

__all__ = [
    "RTStatus",
    "Refusal",
    "enter_realtime",
    "leave_realtime",
    "loop_cpu_plan",
    "make_background",
]

_MCL_CURRENT = 1
_MCL_FUTURE = 2
_MCL_ONFAULT = 4

FIX_SCHED = (
    "run as root, or give the interpreter CAP_SYS_NICE (setcap cap_sys_nice+ep <python>), or "
    "allow it in /etc/security/limits.conf ('@realtime - rtprio 99'); in a container add "
    "--cap-add=sys_nice --ulimit rtprio=99"
)
FIX_MEMLOCK = (
    "run as root, or allow locking ('@realtime - memlock unlimited' in "
    "/etc/security/limits.conf, or ulimit -l unlimited); in a container add --ulimit "
    "memlock=-1 or --cap-add=ipc_lock"
)
FIX_CPUS = "give the run at least two CPUs (taskset, cgroup cpuset or the VM's vCPUs)"


@dataclass(frozen=True)
class Refusal:
    """One thing the OS refused, and how to get it."""

    what: str
    """What was asked for and the error, e.g. ``"SCHED_FIFO 80: EPERM"``."""
    fix: str
    """How to get it."""

    def __str__(self) -> str:
        return f"{self.what}; fix: {self.fix}"


@dataclass(frozen=True)
class RTStatus:
    """What the control loop got from the OS (``rt`` in meta.json and summary.json)."""

    policy: str
    """``"fifo"`` or ``"other"`` (normal time sharing)."""
    priority: int
    """SCHED_FIFO priority (0 under ``"other"``)."""
    cpus: list[int]
    """CPUs the loop's thread may run on."""
    memory_locked: bool
    """Whether the process's memory is locked (mlockall)."""
    worker_cpus: list[int] = field(default_factory=list)
    """CPUs the background workers were sent to."""
    refused: list[str] = field(default_factory=list)
    """What the OS refused, each with its fix."""

    def as_dict(self) -> dict[str, Any]:
        """Plain dict for JSON."""
        return asdict(self)


def _libc() -> Any:
    return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


def loop_cpu_plan(allowed: set[int] | None = None) -> tuple[int, list[int]]:
    """Return ``(loop CPU, worker CPUs)``: the last allowed CPU for the loop, the rest for workers.

    With a single CPU both share it.
    """
    cpus = sorted(allowed if allowed is not None else os.sched_getaffinity(0))
    loop = cpus[-1]
    others = [c for c in cpus if c != loop] or [loop]
    return loop, others


def _lock_memory(libc: Any) -> str | None:
    """mlockall, on fault if the kernel knows MCL_ONFAULT; the error name or None."""
    for flags in (_MCL_CURRENT | _MCL_FUTURE | _MCL_ONFAULT, _MCL_CURRENT | _MCL_FUTURE):
        if libc.mlockall(flags) == 0:
            return None
        err = ctypes.get_errno()
        if err != errno.EINVAL:  # EINVAL: MCL_ONFAULT unknown; try without it
            return errno.errorcode.get(err, str(err))
    return "EINVAL"


def enter_realtime(priority: int, *, cpu: int | None = None, lock_memory: bool = True) -> RTStatus:
    """Give the calling thread real-time treatment, as far as the OS allows.

    Parameters
    ----------
    priority : int
        SCHED_FIFO priority, 1-99; 0 asks for nothing (normal scheduling, no pinning, no lock).
    cpu : int, optional
        CPU to pin the thread to; by default the last one the process may use
        (:func:`loop_cpu_plan`).
    lock_memory : bool
        Whether to mlockall the process.

    Returns
    -------
    RTStatus
        What was obtained; refusals carry the fix and are never raised.
    """
    allowed = os.sched_getaffinity(0)
    loop, others = loop_cpu_plan(allowed)
    if priority == 0:
        return RTStatus("other", 0, sorted(allowed), False)
    if cpu is not None:
        loop = cpu
        others = [c for c in sorted(allowed) if c != cpu] or [cpu]
    refused: list[Refusal] = []
    if len(allowed) < 2:
        refused.append(Refusal(f"only {len(allowed)} CPU: the loop shares it", FIX_CPUS))
    cpus = sorted(allowed)
    try:
        os.sched_setaffinity(0, {loop})
        cpus = [loop]
    except OSError as exc:
        refused.append(Refusal(f"pinning to CPU {loop}: {exc.strerror}", FIX_CPUS))
    locked = False
    if lock_memory:
        err = _lock_memory(_libc())
        locked = err is None
        if err is not None:
            refused.append(Refusal(f"mlockall: {err}", FIX_MEMLOCK))
    policy, prio = "other", 0
    try:
        os.sched_setscheduler(
            0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(int(priority))
        )
        policy, prio = "fifo", int(priority)
    except OSError as exc:
        name = errno.errorcode.get(exc.errno or 0, str(exc.errno))
        refused.append(Refusal(f"SCHED_FIFO {priority}: {name}", FIX_SCHED))
    return RTStatus(policy, prio, cpus, locked, others, [str(r) for r in refused])


def leave_realtime(status: RTStatus) -> None:
    """Undo :func:`enter_realtime` for the calling thread (normal policy, all CPUs, unlock)."""
    if status.policy == "fifo":
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
    if status.memory_locked:
        _libc().munlockall()
    try:
        os.sched_setaffinity(0, set(status.cpus) | set(status.worker_cpus))
    except OSError:
        pass


def make_background(
    tid: int = 0, cpus: list[int] | None = None, *, idle: bool = False
) -> list[str]:
    """Lower a process or thread (``tid``; 0: the caller) to the lowest priority, on ``cpus``.

    The lowest priority is nice 19 of the normal policy by default, SCHED_IDLE with ``idle``.
    A SCHED_IDLE learner on a host busy with other work gets almost no CPU, its heartbeat
    stalls and it would be taken for hung; at nice 19 it still gets a small share. Either way
    it never competes with the SCHED_FIFO loop. Threads started afterwards inherit the
    setting. By default the CPUs are those :func:`loop_cpu_plan` leaves to workers. Returns
    what was refused (usually nothing: lowering oneself needs no privilege).
    """
    if cpus is None:
        _, cpus = loop_cpu_plan()
    refused = []
    try:
        os.sched_setaffinity(tid, set(cpus))
    except OSError as exc:
        refused.append(f"affinity {cpus}: {exc.strerror}")
    try:
        if idle:
            os.sched_setscheduler(tid, os.SCHED_IDLE, os.sched_param(0))
        else:
            os.setpriority(os.PRIO_PROCESS, tid, 19)
    except OSError as exc:
        refused.append(f"{'SCHED_IDLE' if idle else 'nice 19'}: {exc.strerror}")
    return refused
