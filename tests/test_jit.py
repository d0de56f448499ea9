"""The kernel cache: one folder per state of the sources, so a changed callee is never stale."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import evoctl
from evoctl import _jit


def test_the_digest_follows_every_module_of_the_package(tmp_path: Path) -> None:
    copy = tmp_path / "evoctl"
    shutil.copytree(
        Path(evoctl.__file__).parent, copy, ignore=shutil.ignore_patterns("__pycache__")
    )
    before = _jit.source_digest(copy)
    assert before == _jit.source_digest(Path(evoctl.__file__).parent)
    kernels = copy / "control" / "_kernels.py"  # a callee of other modules' kernels
    kernels.write_text(kernels.read_text() + "\n# changed\n")
    assert _jit.source_digest(copy) != before


def test_kernels_are_cached_in_the_folder_of_this_source_state(monkeypatch, tmp_path) -> None:
    import evoctl.models._kernels  # noqa: F401  (its @njit sets numba's cache folder)

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert _jit.cache_dir() == tmp_path / "evoctl" / "numba" / _jit.source_digest()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    assert _jit.cache_dir() == tmp_path / "mine"  # the user's choice is left alone
    assert numba.config.CACHE_DIR  # set by the first @njit, for the kernels of this process


def test_asking_for_the_cache_does_not_import_numba() -> None:
    # the command line asks before anything else, to announce a first run's compilation at once
    import subprocess
    import sys

    code = (
        "import sys; from evoctl._jit import kernels_cached; kernels_cached(); "
        "print('numba' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


_KERNEL_MODULE = """
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from evoctl._jit import njit


@njit
def scaled_sum(x, k):
    s = 0.0
    for v in x:
        s += k * v
    return s
"""

_LOAD_AND_CALL = """
import json, sys
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
import numba
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
import kern

out = {"f64": kern.scaled_sum(np.arange(5.0), 0.5)}
out["hits"] = sum(kern.scaled_sum.stats.cache_hits.values())
out["misses"] = sum(kern.scaled_sum.stats.cache_misses.values())
out["refreshed"] = "numba.cpython.setobj" in sys.modules  # numba's full target set-up
if len(sys.argv) > 1:  # a signature not in the cache still compiles, after the set-up
    out["i64"] = kern.scaled_sum(np.arange(5), 2)
    out["refreshed_after_compile"] = "numba.cpython.setobj" in sys.modules
print(json.dumps(out))
"""


def _call_kernel(tmp_path: Path, *extra: str) -> dict[str, object]:
    import json
    import os
    import subprocess
    import sys

    env = dict(
        os.environ,
        NUMBA_CACHE_DIR=str(tmp_path / "cache"),
        PYTHONPATH=os.pathsep.join([str(tmp_path), str(Path(evoctl.__file__).parent.parent)]),
    )
    argv = [sys.executable, "-c", _LOAD_AND_CALL, *extra]
    out = subprocess.run(argv, capture_output=True, text=True, check=True, env=env, cwd=tmp_path)
    result: dict[str, object] = json.loads(out.stdout)
    return result


@pytest.mark.slow  # a subprocess (python -m evoctl or a fresh interpreter)
def test_a_cached_kernel_loads_without_numbas_compiler_set_up(tmp_path: Path) -> None:
    (tmp_path / "kern.py").write_text(_KERNEL_MODULE)
    first = _call_kernel(tmp_path)
    assert first["misses"] == 1 and first["hits"] == 0 and first["refreshed"]
    again = _call_kernel(tmp_path, "and compile another")
    assert again["hits"] == 1 and again["misses"] == 0
    assert again["f64"] == first["f64"] == 0.5 * sum(range(5))
    assert not again["refreshed"]  # the load skipped the half second of set-up ...
    assert again["i64"] == 20 and again["refreshed_after_compile"]  # ... a compile does not


def test_every_save_and_load_of_a_kernels_cache_holds_the_lock(tmp_path, monkeypatch) -> None:
    # numba's save reads the index, picks a free data file and writes the index back: two
    # processes saving two signatures of one kernel at once could swap them. Whoever holds the
    # lock file's flock excludes every other save and load in that folder.
    import fcntl
    import importlib
    import sys

    from numba.core.caching import IndexDataCacheFile

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path / "cache"))
    (tmp_path / "kern_locked.py").write_text(_KERNEL_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    seen: list[str] = []

    def held_by_someone(self: IndexDataCacheFile) -> bool:
        with open(Path(self._cache_path) / _jit._LOCK_FILE, "a+b") as probe:
            try:
                fcntl.flock(probe, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return True
            fcntl.flock(probe, fcntl.LOCK_UN)
            return False

    def spy(name: str) -> None:
        original = getattr(IndexDataCacheFile, name)

        def wrapped(self: IndexDataCacheFile, *args: object) -> object:
            seen.append(f"{name} {'locked' if held_by_someone(self) else 'UNLOCKED'}")
            return original(self, *args)

        monkeypatch.setattr(IndexDataCacheFile, name, wrapped)

    spy("save")
    spy("load")
    kern = importlib.import_module("kern_locked")
    try:
        assert kern.scaled_sum(np.arange(3.0), 1.0) == 3.0  # a miss: load, compile, save
        kern.scaled_sum._cache.load_overload(  # a hit, from this process's cache object
            kern.scaled_sum.signatures[0], kern.scaled_sum.targetctx
        )
    finally:
        sys.modules.pop("kern_locked", None)
    assert seen == ["load locked", "save locked", "load locked"]


@pytest.mark.slow  # a subprocess (python -m evoctl or a fresh interpreter)
def test_kernels_count_as_cached_only_for_the_checkout_that_compiled_them(
    tmp_path: Path, monkeypatch
) -> None:
    # Two copies of the same sources share the cache folder (same digest), but numba keys its
    # entries on the absolute path of the modules: the second copy still compiles everything.
    import json
    import os
    import subprocess
    import sys

    copies = [tmp_path / name / "pkg" for name in ("first", "second")]
    for copy in copies:
        (copy / "sub").mkdir(parents=True)
        (copy / "__init__.py").write_text("")
        (copy / "sub" / "__init__.py").write_text("")
        (copy / "sub" / "kern.py").write_text(_KERNEL_MODULE)
        (copy / "plain.py").write_text("x = 1\n")  # no kernels: not looked for in the cache
    assert _jit.kernel_dirs(copies[0]) == [copies[0] / "sub"]
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    assert not any(_jit.kernels_cached(copy) for copy in copies)

    code = (
        "import json, numpy as np; from pkg.sub import kern; "
        "from numba.core.caching import UserProvidedCacheLocator as L; "
        "kern.scaled_sum(np.arange(3.0), 1.0); "
        "print(json.dumps(L.get_suitable_cache_subpath(kern.__file__)))"
    )
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join([str(copies[0].parent), str(Path(evoctl.__file__).parents[1])]),
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    assert json.loads(out.stdout) == _jit.numba_subpath(copies[0] / "sub")  # numba's own key
    assert _jit.kernels_cached(copies[0])
    assert not _jit.kernels_cached(copies[1])  # same sources, another path: compiles anew


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.floats(min_value=-1e300, max_value=1e300) | st.sampled_from([0.0, 1.0, math.nan]),
        min_size=1,
        max_size=40,
    )
)
def test_the_kernels_median_is_numpys(values: list[float]) -> None:
    # ident's chunk ratios use their own median (no numba.np.arraymath to import at a load)
    from evoctl.ident._kernels import _median

    x = np.array(values)
    expected = np.median(x)
    got = _median(x.copy())
    assert (math.isnan(got) and math.isnan(expected)) or got == expected


@pytest.mark.parametrize(
    ("line", "declares"),
    [
        ("from evoctl._jit import njit", True),
        ("from evoctl._jit import njit_inline", True),
        ("from evoctl._jit import njit, njit_inline", True),
        ("from evoctl._jit import njit as jit", False),  # not the project's spelling
        ("# from evoctl._jit import njit", False),
    ],
)
def test_a_module_declares_kernels_by_its_import_line(tmp_path: Path, line: str, declares) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "kern.py").write_text(f'"""Kernels."""\n\n{line}\n')
    assert _jit.kernel_dirs(tmp_path) == ([tmp_path / "sub"] if declares else [])


def test_the_inlined_plant_step_is_the_called_one_to_the_last_bit() -> None:
    # njit_inline changes where the code sits, not what it computes: the plant's sample
    # period, whose integrator inlines the right-hand side and the accelerations, equals the
    # plain Python execution of the same source (numba's py_func), state and readings bit for
    # bit, on and off the pitch stops.
    from evoctl.plants import _kernels as pk
    from evoctl.plants.heli2dof import Heli2DOF

    plant = Heli2DOF()
    plant.reset(theta0=-0.5)
    coef = plant._filter_for(0.01)
    rng = np.random.default_rng(7)
    args = [(float(a), float(b)) for a, b in rng.uniform(-24.0, 24.0, size=(50, 2))]
    states = []
    for step in (pk.step_and_sample, _python_step_and_sample(pk)):
        w, s, y = plant._w.copy(), plant._s.copy(), plant._y.copy()
        rows = []
        for vp, vy in args:
            step(w, plant._p, plant._cfg, vp, vy, 0.01, -0.02, 0.01, s, coef, 0.0, 0.0, y)
            rows.append(np.concatenate([w, s, y]))
        states.append(np.array(rows))
    assert np.array_equal(states[0], states[1])


def _python_step_and_sample(pk):
    """``step_and_sample`` run by the interpreter, with its callees also in Python."""
    import types

    names = ["accelerations", "constrained_rhs", "sanitize", "integrate_interval", "advance",
             "quantize", "sample_sensors", "step_and_sample"]  # fmt: skip
    ns = {"math": math, "np": np}
    for name in names:
        f = getattr(pk, name).py_func
        ns[name] = types.FunctionType(f.__code__, ns, name)
    return ns["step_and_sample"]
