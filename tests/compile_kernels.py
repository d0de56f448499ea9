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
    """The tuning loop (the largest kernel, about 14 s of CPU), then 12 s of a fast `paper` run.

    The run compiles the chunked loop, the plant, the supervisor's row scan and the LQR+I
    baseline; by its first learner instance (at 10 s) the identification kernels are cached.
    """
    import numpy as np

    from evoctl.control.tune import TuningLoop
    from evoctl.runtime.run import RunOptions, run_experiment
    from evoctl.runtime.scenario import load_scenario

    TuningLoop(rng=np.random.default_rng(0))
    with tempfile.TemporaryDirectory() as tmp:
        options = RunOptions(
            scenario=load_scenario("paper"),
            out=Path(tmp) / "run",
            mode="fast",
            seed=0,
            duration=12.0,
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
