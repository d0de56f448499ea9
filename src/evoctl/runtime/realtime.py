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
    "Check",
    "JitterStats",
    "RTStatus",
    "Refusal",
    "enter_realtime",
    "host_checks",
    "leave_realtime",
    "loop_cpu_plan",
    "make_background",
    "measure_jitter",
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


@dataclass(frozen=True)
class JitterStats:
    """Lateness of a bare periodic loop (no plant, no controller): the host's share of jitter."""

    period: float
    """Period (s)."""
    periods: int
    """Periods measured."""
    policy: str
    """Scheduling the loop ran under (``"fifo"`` or ``"other"``)."""
    priority: int
    """SCHED_FIFO priority (0 under ``"other"``)."""
    p50: float
    """Median lateness of the wake-up after the deadline (s)."""
    p99: float
    """99th percentile of the lateness (s)."""
    max: float
    """Largest lateness (s)."""
    late: int
    """Periods woken up a whole period or more late (missed)."""

    def as_dict(self) -> dict[str, Any]:
        """Plain dict for JSON."""
        return asdict(self)


def measure_jitter(period: float, periods: int, *, priority: int = 0) -> JitterStats:
    """Run a bare loop on an absolute grid and measure how late each wake-up is.

    The loop sleeps with :class:`evoctl.clock.MonotonicClock` (OS sleep, then a short spin),
    as the control loop does. With ``priority`` > 0 the calling thread asks for SCHED_FIFO,
    one CPU and locked memory (:func:`enter_realtime`) for the measurement and is put back
    afterwards; the policy actually obtained is reported.

    Parameters
    ----------
    period : float
        Period (s), > 0.
    periods : int
        Periods to measure (>= 10).
    priority : int
        SCHED_FIFO priority (1-99) or 0 for normal scheduling.
    """
    import gc

    import numpy as np

    from evoctl.clock import MonotonicClock

    clock = MonotonicClock()
    late = np.zeros(int(periods))
    status = enter_realtime(priority)
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        t0 = clock.now() + period
        for k in range(int(periods)):
            target = t0 + k * period
            clock.sleep_until(target)
            late[k] = clock.now() - target
    finally:
        if was_enabled:
            gc.enable()
        leave_realtime(status)
    return JitterStats(
        period=float(period),
        periods=int(periods),
        policy=status.policy,
        priority=status.priority,
        p50=float(np.percentile(late, 50)),
        p99=float(np.percentile(late, 99)),
        max=float(late.max()),
        late=int(np.sum(late >= period)),
    )


@dataclass(frozen=True)
class Check:
    """One fact about the host, whether it suits real time, and the fix when it does not."""

    name: str
    """What was looked at."""
    value: str
    """What was found."""
    ok: bool
    """Whether it suits a real-time run."""
    fix: str = ""
    """How to close the gap (empty when ``ok``)."""

    def as_dict(self) -> dict[str, Any]:
        """Plain dict for JSON."""
        return asdict(self)


def _read(path: str) -> str | None:
    try:
        with open(path, encoding="utf-8") as f:
            return f.read().strip()
    except OSError:
        return None


def _limit(resource_id: int) -> str:
    import resource

    soft, hard = resource.getrlimit(resource_id)

    def fmt(v: int) -> str:
        return "unlimited" if v == resource.RLIM_INFINITY else str(v)

    return f"{fmt(soft)} (hard {fmt(hard)})"


def host_checks() -> list[Check]:
    """Look at what this host allows for real time (no change is left behind).

    Scheduling policies and their priority ranges, whether SCHED_FIFO and mlockall are
    granted (each tried and undone on the calling thread), the RT limits and throttling, the
    CPUs, the kernel's preemption model, the clock's resolution and the CPU frequency governor
    where the host shows it.
    """
    import platform
    import resource
    import time

    checks: list[Check] = []
    ranges = ", ".join(
        f"{name} {os.sched_get_priority_min(p)}-{os.sched_get_priority_max(p)}"
        for name, p in (("FIFO", os.SCHED_FIFO), ("RR", os.SCHED_RR))
    )
    checks.append(Check("policies", f"{ranges}; OTHER, BATCH, IDLE", True))
    granted = enter_realtime(1, lock_memory=True)
    leave_realtime(granted)
    fifo_ok = granted.policy == "fifo"
    checks.append(
        Check(
            "SCHED_FIFO",
            "granted" if fifo_ok else "refused",
            fifo_ok,
            "" if fifo_ok else FIX_SCHED,
        )
    )
    checks.append(
        Check(
            "mlockall",
            "granted" if granted.memory_locked else "refused",
            granted.memory_locked,
            "" if granted.memory_locked else FIX_MEMLOCK,
        )
    )
    checks.append(Check("RLIMIT_RTPRIO", _limit(resource.RLIMIT_RTPRIO), True))
    checks.append(Check("RLIMIT_MEMLOCK", _limit(resource.RLIMIT_MEMLOCK), True))
    runtime = _read("/proc/sys/kernel/sched_rt_runtime_us")
    period = _read("/proc/sys/kernel/sched_rt_period_us")
    if runtime is not None and period is not None:
        checks.append(
            Check(
                "RT throttling",
                f"{runtime} us of every {period} us",
                True,
                "",
            )
        )
    cpus = sorted(os.sched_getaffinity(0))
    checks.append(
        Check(
            "CPUs",
            f"{len(cpus)} usable ({', '.join(map(str, cpus))}) of {os.cpu_count()}",
            len(cpus) >= 2,
            "" if len(cpus) >= 2 else FIX_CPUS,
        )
    )
    isolated = _read("/sys/devices/system/cpu/isolated") or ""
    checks.append(
        Check(
            "isolated CPUs",
            isolated or "none",
            bool(isolated),
            ""
            if isolated
            else "boot with isolcpus=N nohz_full=N irqaffinity=0 (N: the loop's CPU)",
        )
    )
    version = platform.version()
    rt_kernel = _read("/sys/kernel/realtime") == "1" or "PREEMPT_RT" in version
    model = "PREEMPT_RT" if rt_kernel else ("PREEMPT" if "PREEMPT" in version else "none")
    checks.append(
        Check(
            "kernel",
            f"{platform.release()} ({model} preemption)",
            rt_kernel,
            "" if rt_kernel else "a PREEMPT_RT kernel (mainline since 6.12) bounds the tail",
        )
    )
    res = time.clock_getres(time.CLOCK_MONOTONIC)
    checks.append(Check("clock resolution", f"{res * 1e9:.0f} ns (CLOCK_MONOTONIC)", res <= 1e-6))
    governors = sorted(
        {
            g
            for c in cpus
            if (g := _read(f"/sys/devices/system/cpu/cpu{c}/cpufreq/scaling_governor"))
        }
    )
    if governors:
        perf = governors == ["performance"]
        checks.append(
            Check(
                "CPU governor",
                ", ".join(governors),
                perf,
                "" if perf else "cpupower frequency-set -g performance",
            )
        )
    else:
        checks.append(Check("CPU governor", "not visible (virtual machine?)", True))
    return checks
