"""The first run's compilation: what it says, and a helper that compiles beside it.

With the kernel cache empty (a new install or a change of the sources: :mod:`evoctl._jit`), a
process compiles each kernel as it first calls it, one after the other: the tuning loop at
the start (about half of the compilation), the loop's kernels, then, once the first window is
full, those of the identification (about a quarter). :func:`start_compile_helper` compiles the
latter in a second process on another CPU meanwhile, so that they are in the cache when they
are needed (numba's cache is locked for each save and load). It computes nothing a run uses
but machine code, the same the run would compile: no number changes. ``evoctl run`` starts it
beside its first run, and the campaign's workers' server (:mod:`evoctl.campaign.forkserver`)
beside its warm-up run.
"""

from __future__ import annotations

import os
import subprocess
import sys

__all__ = ["FIRST_RUN_NOTICE", "idle_cpu", "start_compile_helper"]

FIRST_RUN_NOTICE = "compiling kernels (first run only, about 30 s; cached afterwards) ..."
"""What a command says before it compiles the kernels."""


def idle_cpu() -> bool:
    """Whether a CPU is free for the compiling helper (1-minute load average).

    On a busy host the helper only takes CPU time from the run: measured on the 2-core host at
    a load of 5-14, the run's own compilation fell by 8-11 s of CPU time, but its wall time
    rose (65 s against 51 s; 186 s against 158 s), as the helper's extra work (its own imports
    and numba's set-up, the kernels both compile) came out of the same CPUs.
    """
    try:
        cpus = len(os.sched_getaffinity(0))
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # not on this platform: no helper
        return False
    return load <= cpus - 1.0


def start_compile_helper(budget: float) -> subprocess.Popen[bytes]:
    """Start a process that compiles the learner's identification kernels into the cache.

    Parameters
    ----------
    budget : float
        The learner's budget scale (``LearnerConfig.budget_scale``) of the run beside it.

    Returns
    -------
    subprocess.Popen
        The helper: kill and wait for it when the run beside it is done (what it has not
        saved by then, the run compiled for itself).
    """
    code = (
        "from evoctl.runtime.learner import LearnerConfig, warm_up_identification\n"
        f"warm_up_identification(LearnerConfig(budget_scale={float(budget)!r}))\n"
    )
    return subprocess.Popen(
        [sys.executable, "-c", code],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
