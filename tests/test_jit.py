"""The kernel cache: one folder per state of the sources, so a changed callee is never stale."""

from __future__ import annotations

import shutil
from pathlib import Path

import numba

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
