import threading

from evoctl.runtime.mailbox import LatestValueMailbox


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
