"""Key files and the per-session replay guard."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.errors import ConfigError
from evoctl.io.auth import (
    KEY_SIZE,
    ReplayGuard,
    default_key_path,
    derive_session_key,
    load_key,
    load_or_create_key,
    make_tag,
    tag_ok,
)


def test_key_file_is_made_0600_and_reused(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "plant.key"
    key, where, created = load_or_create_key(path)
    assert created and where == path and len(key) == KEY_SIZE
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert path.read_text().strip() == key.hex()
    assert not [p for p in path.parent.iterdir() if p.name != "plant.key"]  # no temp file left
    again, _, created_again = load_or_create_key(path)
    assert again == key and not created_again
    assert load_key(path) == key


def test_two_servers_make_different_keys(tmp_path: Path) -> None:
    a, _, _ = load_or_create_key(tmp_path / "a.key")
    b, _, _ = load_or_create_key(tmp_path / "b.key")
    assert a != b


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o644, 0o660])
def test_readable_by_others_is_refused_with_the_fix(tmp_path: Path, mode: int) -> None:
    path = tmp_path / "plant.key"
    load_or_create_key(path)
    os.chmod(path, mode)
    with pytest.raises(ConfigError, match=f"chmod 600 {path}"):
        load_key(path)
    with pytest.raises(ConfigError, match="other users"):
        load_or_create_key(path)


@pytest.mark.parametrize("text", ["", "zz" * 32, "ab" * 31, "ab" * 33, "\x00\xff"])
def test_bad_key_file_contents(tmp_path: Path, text: str) -> None:
    path = tmp_path / "plant.key"
    path.write_text(text, encoding="latin-1")
    os.chmod(path, 0o600)
    with pytest.raises(ConfigError, match="64 hex digits"):
        load_key(path)


def test_missing_key_file_says_how_to_make_it(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="evoctl plant-server --key-file"):
        load_key(tmp_path / "none.key")
    with pytest.raises(ConfigError, match="not a regular file"):
        load_key(tmp_path)


def test_default_key_path(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    assert default_key_path() == tmp_path / "evoctl" / "plant.key"


def test_tags_and_session_keys() -> None:
    key = bytes(range(32))
    tag = make_tag(key, b"data")
    assert len(tag) == 16 and tag_ok(key, b"data", tag)
    assert not tag_ok(key, b"datb", tag) and not tag_ok(bytes(32), b"data", tag)
    k1 = derive_session_key(key, 1, b"a" * 16, b"b" * 16)
    assert k1 != derive_session_key(key, 1, b"a" * 16, b"c" * 16)
    assert k1 != derive_session_key(key, 2, b"a" * 16, b"b" * 16)


@settings(deadline=None)  # a loaded machine is slow, not wrong
@given(st.lists(st.integers(1, 50), min_size=1, max_size=40))
def test_replay_guard_accepts_only_increasing(seqs: list[int]) -> None:
    guard = ReplayGuard(1.0)
    taken = []
    for s in seqs:
        if guard.check(s, 0.0, 0.0) is None:
            guard.accept(s, 0.0, 0.0)
            taken.append(s)
        else:
            assert guard.check(s, 0.0, 0.0) == "replay"
    assert taken == sorted(set(taken)) and taken[0] == seqs[0]


def test_replay_guard_age_is_relative_to_the_fastest_datagram() -> None:
    guard = ReplayGuard(0.05)
    guard.accept(1, t_sent=100.0, t_recv=3.0)  # clocks differ by 97 s: no matter
    assert guard.check(2, 100.01, 3.01 + 0.049) is None
    assert guard.check(2, 100.01, 3.01 + 0.051) == "stale"
    guard.accept(2, 100.02, 3.01)  # 10 ms faster than the first: the new reference
    assert guard.check(3, 100.03, 3.02 + 0.049) is None
    assert guard.check(3, 100.03, 3.02 + 0.051) == "stale"
