"""Atomic writes: the old file or the new one, never a half-written one, and no leftovers."""

from __future__ import annotations

from pathlib import Path

import pytest

from evoctl._atomic import atomic_path, write_text_atomic


def test_write_replaces_the_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old", encoding="utf-8")
    write_text_atomic(target, "new", fsync=True)
    assert target.read_text(encoding="utf-8") == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_a_failing_write_keeps_the_old_file(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old", encoding="utf-8")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half", encoding="utf-8")
        raise RuntimeError("disk full")
    assert target.read_text(encoding="utf-8") == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]


def test_new_files_get_ordinary_permissions_not_the_temporary_files_owner_only(
    tmp_path: Path,
) -> None:
    import os

    old = os.umask(0o022)
    try:
        write_text_atomic(tmp_path / "summary.json", "{}")
        with atomic_path(tmp_path / "secret", mode=0o600) as tmp:
            tmp.write_text("key")
    finally:
        os.umask(old)
    assert (tmp_path / "summary.json").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "secret").stat().st_mode & 0o777 == 0o600
