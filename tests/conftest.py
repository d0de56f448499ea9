"""Shared fixtures, and the compilation of the kernels before a parallel run's workers start."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    import numpy as np

# One BLAS thread per process: the workers of `pytest -n N` already share the cores, and
# OpenBLAS's threads waiting on each other then cost more than they compute for the tests'
# small matrices (measured on a loaded 2-core host: lstsq of a 1000 x 52 matrix, 21 ms of CPU
# with 2 threads, 1.1 ms with 1). Set before numpy is first imported; the workers inherit it.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# PYTHONDONTWRITEBYTECODE is honoured as it is: a bytecode folder of the run's own
# (PYTHONPYCACHEPREFIX) would also hide the bytecode pip wrote for the installed packages, which
# then compile from source in every process. Measured in a fresh virtual environment: a worker's
# collection 13.3 s of CPU with such a folder, 8.2 s without; a fresh-clone run 145 s of CPU
# with it, 126 s without.


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator, so that every test is deterministic."""
    import numpy as np

    return np.random.default_rng(20260101)


def _hypothesis_without_deadlines() -> None:
    # A wall-clock deadline per example fails a correct test on a loaded machine (the first call
    # may also compile a kernel); the tests bound their work by max_examples instead.
    from hypothesis import settings

    settings.register_profile("evoctl", deadline=None)
    settings.load_profile("evoctl")


_hypothesis_without_deadlines()


# --- compiling the kernels once, before the workers of `pytest -n N` need them -------------------
#
# Without cached kernels (a fresh clone, or any change of evoctl's sources: evoctl._jit keeps one
# cache per source state), every xdist worker compiles the kernels its tests call, one after the
# other, and two workers often compile the same kernel at the same time: measured on a fresh
# clone, 51 s of compilation CPU time in the two workers, 19 s of it twice. Instead the
# controller starts two processes that compile disjoint groups of the product's kernels into the
# cache (each save and load of a kernel's cache holds evoctl._jit's file lock, so two processes
# saving one kernel cannot mix up its index), and the workers collect meanwhile and wait before
# their first test, then load the kernels from the cache. Kernels only tests compile (fitnesses
# defined in test modules, odd argument layouts) are still compiled by the worker that needs them.

_WAIT_ENV = "EVOCTL_TEST_KERNELS_COMPILING"
"""A lock file, held by the compiling processes while they run; a worker waits for it."""
_SCRIPT = Path(__file__).with_name("compile_kernels.py")

_compiling: list[tuple[str, subprocess.Popen[bytes], Any]] = []


def _xdist_controller(config: pytest.Config) -> bool:
    if hasattr(config, "workerinput"):  # a worker
        return False
    n = config.getoption("numprocesses", default=None)
    return bool(n) and config.getoption("dist", default="no") != "no"


def pytest_configure(config: pytest.Config) -> None:
    if not _xdist_controller(config) or os.environ.get("NUMBA_DISABLE_JIT") == "1":
        return
    from evoctl._jit import kernels_cached

    if kernels_cached():
        return
    try:
        import fcntl
    except ImportError:  # not POSIX: compile first, then let the workers start
        fcntl = None
    lock_fd = -1
    if fcntl is not None:
        lock_fd, lock_path = tempfile.mkstemp(prefix="evoctl-compiling-", suffix=".lock")
        fcntl.flock(lock_fd, fcntl.LOCK_EX)
        os.environ[_WAIT_ENV] = lock_path  # the workers inherit it
    from tests.compile_kernels import GROUPS

    for name in GROUPS:
        log = tempfile.TemporaryFile()
        # Each child holds a copy of the locked descriptor: the lock is free once both exited.
        proc = subprocess.Popen(
            [sys.executable, str(_SCRIPT), name],
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            pass_fds=(lock_fd,) if lock_fd >= 0 else (),
        )
        _compiling.append((name, proc, log))
    if lock_fd >= 0:
        os.close(lock_fd)
    else:
        _wait_for_compilers()
    print(
        f"compiling the kernels in {len(_compiling)} processes (none cached); the workers wait "
        "for them before their first test",
        file=sys.stderr,
    )


def pytest_collection_finish(session: pytest.Session) -> None:
    lock_path = os.environ.get(_WAIT_ENV)
    if lock_path is None or not hasattr(session.config, "workerinput"):
        return
    import fcntl

    try:
        fd = os.open(lock_path, os.O_RDONLY)
    except OSError:  # removed: the compilers are long done
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_SH)  # blocks until both compiling processes exited
    finally:
        os.close(fd)


def _wait_for_compilers() -> list[str]:
    """Wait for the compiling processes; return a line on each (its time, or why it failed)."""
    lines = []
    for name, proc, log in _compiling:
        code = proc.wait()
        log.seek(0)
        last = (log.read().decode(errors="replace").strip().splitlines() or [""])[-1]
        if code == 0:
            lines.append(f"kernels compiled before the tests: {name}, {last}")
        else:  # the tests compiled for themselves; the cause is worth a look
            lines.append(f"warning: compiling {name} failed (exit {code}): {last}")
    return lines


def pytest_terminal_summary(terminalreporter: Any) -> None:
    if not _compiling:
        return
    for line in _wait_for_compilers():
        terminalreporter.write_line(line)
    for _, _, log in _compiling:
        log.close()
    _compiling.clear()
    lock_path = os.environ.pop(_WAIT_ENV, None)
    if lock_path is not None:
        os.unlink(lock_path)


def pytest_keyboard_interrupt() -> None:
    for _, proc, _ in _compiling:  # a cache entry is written whole or not at all
        proc.kill()
