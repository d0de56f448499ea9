import multiprocessing as mp
import threading

import numpy as np
import pytest

from evoctl.control.pid import DecoupledGains, PIDGains
from evoctl.errors import ConfigError
from evoctl.runtime.mailbox import (
    GainSet,
    LatestValueMailbox,
    SharedGainsMailbox,
    SharedMailbox,
)

G = DecoupledGains(PIDGains(1.0, 2.0, 3.0), PIDGains(4.0, 5.0, 6.0))


def test_latest_value_semantics():
    box: LatestValueMailbox[int] = LatestValueMailbox()
    assert box.take() is None
    box.post(1)
    box.post(2)  # replaces 1, which was never taken
    assert box.take() == 2
    assert box.take() is None  # taken once
    assert box.post(3) == 3 and box.posted == 3
    assert box.take() == 3


def test_in_process_mailbox_with_a_thread_writer():
    box: LatestValueMailbox[tuple[int, int]] = LatestValueMailbox()
    n = 20000

    def writer() -> None:
        for k in range(1, n + 1):
            box.post((k, -k))

    th = threading.Thread(target=writer)
    th.start()
    seen = []
    for _ in range(10 * n):  # bounded polling
        v = box.take()
        if v is not None:
            assert v[1] == -v[0]
            seen.append(v[0])
        if not th.is_alive() and v is None:
            break
    th.join(timeout=30)
    v = box.take()
    if v is not None:
        seen.append(v[0])
    assert seen == sorted(set(seen)) and seen[-1] == n


def test_shared_mailbox_round_trip():
    box = SharedMailbox.create(3)
    try:
        assert box.take() is None
        box.post([1.0, 2.0, 3.0])
        other = SharedMailbox.attach(box.name, 3)
        np.testing.assert_array_equal(other.take(), [1.0, 2.0, 3.0])
        assert other.take() is None
        box.post([4.0, 5.0, 6.0])
        box.post([7.0, 8.0, 9.0])
        np.testing.assert_array_equal(other.take(), [7.0, 8.0, 9.0])
        assert box.sequence == 6
        with pytest.raises(ConfigError, match="3 values"):
            box.post([1.0])
        other.close()
    finally:
        box.close()
        box.unlink()
    with pytest.raises(ConfigError, match="payload size"):
        SharedMailbox.create(0)


def test_shared_gains_mailbox():
    gm = SharedGainsMailbox.create()
    try:
        reader = SharedGainsMailbox.attach(gm.box.name)
        gm.post(GainSet(12, G))
        assert reader.take() == GainSet(12, G)
        assert reader.take() is None
        reader.box.close()
    finally:
        gm.box.close()
        gm.box.unlink()


N_POSTS = 30000
PAYLOAD = 64


def _mailbox_writer(name: str) -> None:
    box = SharedMailbox.attach(name, PAYLOAD)
    v = np.empty(PAYLOAD)
    for k in range(1, N_POSTS + 1):
        v[:] = k
        v[-1] = -k
        box.post(v)
    box.close()


@pytest.mark.slow
def test_shared_mailbox_consistent_under_a_concurrent_writer_process():
    box = SharedMailbox.create(PAYLOAD)
    ctx = mp.get_context("fork")
    proc = ctx.Process(target=_mailbox_writer, args=(box.name,))
    try:
        proc.start()
        seen = []
        misses = 0
        for _ in range(2_000_000):  # bounded polling, no sleeps
            a = box.take()
            if a is None:
                misses += 1
                if not proc.is_alive() and box.sequence == 2 * N_POSTS:
                    break
                continue
            k = a[0]
            assert np.all(a[:-1] == k) and a[-1] == -k  # never a torn payload
            seen.append(int(k))
        proc.join(timeout=60)
        assert proc.exitcode == 0
        a = box.take()
        if a is not None:
            seen.append(int(a[0]))
        assert seen == sorted(set(seen))  # each value taken once, in order
        assert seen[-1] == N_POSTS
        assert len(seen) > 1  # the reader really ran alongside the writer
    finally:
        if proc.is_alive():
            proc.kill()
        box.close()
        box.unlink()
