"""Compile a group of evoctl's kernels into the cache: ``python tests/compile_kernels.py GROUP``.

``tests/conftest.py`` runs the groups in parallel processes before the workers of ``pytest -n N``
start, when nothing is cached (a fresh clone, or any change of the sources). Each group calls
what the product calls, with the product's argument types, so that the tests load these kernels
instead of compiling them; the groups are disjoint so that the processes share no work. The last
line printed is the group's CPU and wall time.
"""

from __future__ import annotations

import os
import resource
import sys
import tempfile
import time
from pathlib import Path


def group_lock_env(group: str) -> str:
    """Name of the variable that holds the path of ``group``'s lock file (tests/conftest.py).

    The group's process holds the file locked while it runs; without the variable (a group
    run by hand, or not on POSIX) there is nothing to wait for.
    """
    return "EVOCTL_TEST_KERNELS_COMPILING_" + group.upper().replace("-", "_")


def wait_for(group: str) -> None:
    """Return once ``group``'s process has exited (its kernels are cached, or it failed)."""
    path = os.environ.get(group_lock_env(group))
    if path is None:
        return
    import fcntl

    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # removed: the group is long done
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_SH)  # blocks while the group's process holds it
    finally:
        os.close(fd)


def tuning_and_run() -> None:
    """The tuning loop (the largest kernel), then fast `paper` runs: 5 s, then 12 s.

    The first run, which ends before the learner's first instance (at 10 s), compiles the
    chunked loop, the plant, the supervisor's row scan and the LQR+I baseline; the second one
    reaches the first instances, whose identification kernels the other group compiles: it
    waits for that group first, or it would compile them a second time (measured: this group
    alone 25.7 s of CPU, 15.0 s with the identification's kernels cached).
    """
    import numpy as np

    from evoctl.control.tune import TuningLoop
    from evoctl.runtime.run import RunOptions, run_experiment
    from evoctl.runtime.scenario import load_scenario

    TuningLoop(rng=np.random.default_rng(0))
    with tempfile.TemporaryDirectory() as tmp:
        for k, duration in enumerate((5.0, 12.0)):
            if k == 1:
                wait_for("identification")
            options = RunOptions(
                scenario=load_scenario("paper"),
                out=Path(tmp) / f"run{k}",
                mode="fast",
                seed=0,
                duration=duration,
            )
            run_experiment(options)


def identification() -> None:
    """The learner's identification and rating kernels (as `evoctl run`'s first-run helper).

    Then the basis of a window with an excluded segment (a plant change or a push inside the
    window: the campaign's cells, fast runs of scenarios with events), about 4 s of CPU.
    """
    import numpy as np

    from evoctl.ident.criterion import exclude_segments, prepare_window
    from evoctl.runtime.learner import LearnerConfig, warm_up_identification

    warm_up_identification(LearnerConfig())
    rng = np.random.default_rng(0)
    u = rng.normal(size=(1000, 2))
    y = np.cumsum(0.01 * rng.normal(size=(1000, 2)), axis=0)
    exclude_segments(prepare_window(u, y, 0.01), [(400, 449)])


GROUPS = {"identification": identification, "tuning-and-run": tuning_and_run}


if __name__ == "__main__":
    t0 = time.perf_counter()
    GROUPS[sys.argv[1]]()
    ru = resource.getrusage(resource.RUSAGE_SELF)
    print(f"{ru.ru_utime + ru.ru_stime:.1f} s CPU, {time.perf_counter() - t0:.1f} s")
