"""Compile a group of evoctl's kernels into the cache: ``python tests/compile_kernels.py GROUP``.

``tests/conftest.py`` runs the groups in parallel processes before the workers of ``pytest -n N``
start, when nothing is cached (a fresh clone, or any change of the sources). Each group calls
what the product calls, with the product's argument types, so that the tests load these kernels
instead of compiling them; the groups are disjoint so that the processes share no work. The last
line printed is the group's CPU and wall time.
"""

from __future__ import annotations

import resource
import sys
import tempfile
import time
from pathlib import Path


def tuning_and_run() -> None:
    """The tuning loop (the largest kernel), then the first 5 s of a fast `paper` run.

    The run compiles the chunked loop, the plant, the supervisor's row scan and the LQR+I
    baseline, and ends before the learner's first instance (at 10 s), whose kernels are the
    other group's: a run reaching it before that group has cached them would compile them a
    second time (measured: this group with a 12 s run 25.7 s of CPU alone, 15.0 s with the
    identification's kernels cached; with the 5 s run 15.0 s, and a 30 s run afterwards
    compiles nothing).
    """
    import numpy as np

    from evoctl.control.pid import PID, PIDGains
    from evoctl.control.tune import TuningLoop
    from evoctl.runtime.run import RunOptions, run_experiment
    from evoctl.runtime.scenario import load_scenario

    TuningLoop(rng=np.random.default_rng(0))
    pid = PID(PIDGains(1.0, 1.0, 0.1), 0.01, -24.0, 24.0)  # a gain change on a live PID
    pid.step(0.0, 0.0)
    pid.set_gains(PIDGains(2.0, 1.0, 0.1))
    pid.step(0.0, 0.0)
    with tempfile.TemporaryDirectory() as tmp:
        options = RunOptions(
            scenario=load_scenario("paper"),
            out=Path(tmp) / "run",
            mode="fast",
            seed=0,
            duration=5.0,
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


GROUPS = {"tuning-and-run": tuning_and_run, "identification": identification}


if __name__ == "__main__":
    t0 = time.perf_counter()
    GROUPS[sys.argv[1]]()
    ru = resource.getrusage(resource.RUSAGE_SELF)
    print(f"{ru.ru_utime + ru.ru_stime:.1f} s CPU, {time.perf_counter() - t0:.1f} s")
