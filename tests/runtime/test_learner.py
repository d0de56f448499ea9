"""Tests of the learning layer: the in-process Learner and the LearnerProcess worker."""

from __future__ import annotations

import os
import pickle
import signal
import time

import numpy as np
import pytest

from evoctl.control.tune import FALLBACK_GAINS
from evoctl.errors import ConfigError
from evoctl.ident import closed_loop_data
from evoctl.models.linear import from_params
from evoctl.plants.heli2dof import HeliParams, get_params
from evoctl.runtime.learner import (
    InstanceRequest,
    InstanceResult,
    Learner,
    LearnerConfig,
    LearnerProcess,
)
from evoctl.runtime.supervisor import Supervisor, SupervisorConfig
from evoctl.runtime.window import SharedWindow

NOMINAL = get_params()
MODEL0 = from_params(NOMINAL)


def _rows(duration: float, seed: int, params: HeliParams = NOMINAL) -> np.ndarray:
    d = closed_loop_data(params, rng=np.random.default_rng(seed), duration=duration)
    return np.column_stack([d.t, d.u, d.y, d.ref])


@pytest.fixture(scope="module")
def data() -> np.ndarray:
    return _rows(12.0, 3)


def test_config_scaling() -> None:
    c = LearnerConfig(budget_scale=0.5).scaled()
    assert (c.ident_population, c.ident_generations) == (5, 2)  # round(2.5) = 2 (even rounding)
    assert (c.tune_population, c.tune_generations) == (15, 10)
    assert c.budget_scale == 1.0
    tiny = LearnerConfig(budget_scale=0.01).scaled()
    assert (tiny.ident_population, tiny.ident_generations) == (2, 1)
    assert (tiny.tune_population, tiny.tune_generations) == (2, 1)
    assert LearnerConfig().scaled() == LearnerConfig()
    with pytest.raises(ConfigError, match="budget_scale"):
        LearnerConfig(budget_scale=0.0)
    with pytest.raises(ConfigError, match="structure"):
        LearnerConfig(structure="full")


def test_instance_reports_eq10_times(data: np.ndarray) -> None:
    learner = Learner(LearnerConfig(), rng=np.random.default_rng(0))
    res = learner.instance(data[:1000], model=MODEL0, live_gains=FALLBACK_GAINS, tune=True)
    assert res.t == data[999, 0] and res.window == (data[0, 0], data[999, 0])
    assert res.tune is not None and res.tune_history is not None
    assert res.tuned_model == MODEL0  # the first instance cannot beat the model by 0.5 nat
    assert res.ident_history is not None and res.ident_history.best.shape == (6,)
    assert res.T_M == res.ident.T_M > 0 and res.T_C == res.tune.T_C > 0
    assert res.T(1000, 0.01) == pytest.approx(10.0 + res.T_M + res.T_C)
    assert res.tune.live_itae is not None
    no_tune = learner.instance(data[1:1001], model=MODEL0, live_gains=None, tune=False)
    assert no_tune.tune is None and no_tune.T_C == 0.0 and no_tune.tune_history is None
    with pytest.raises(ConfigError, match="shape"):
        learner.instance(data[:100, :5], model=MODEL0, live_gains=None, tune=False)


def test_the_instance_tunes_on_the_model_the_supervisor_keeps(data: np.ndarray) -> None:
    sup = Supervisor(SupervisorConfig(replace_improvement=0.0), model=MODEL0, gains=FALLBACK_GAINS)
    learner = Learner(LearnerConfig(), rng=np.random.default_rng(0))
    with pytest.raises(ConfigError, match="bound to the model in use"):
        other = MODEL0._replace(k11=0.9 * MODEL0.k11)
        learner.instance(data[:1000], model=other, live_gains=None, tune=True,
                         choice=sup.model_choice)  # fmt: skip
    res = learner.instance(
        data[:1000], model=sup.model, live_gains=FALLBACK_GAINS, tune=True,
        choice=sup.model_choice,
    )  # fmt: skip
    sup.on_identification(res.t, res.ident)
    assert res.tuned_model == sup.model  # one rule, the supervisor's: both keep the same model
    # replaced by 0.12 nat: the default margin (0.5 nat) would have kept MODEL0
    assert sup.model != MODEL0 and res.ident.criterion > res.ident.current_criterion - 0.5


def test_the_loops_beat_once_per_generation_and_the_state_stays_small(data: np.ndarray) -> None:
    beat = np.zeros(1, dtype=np.int64)
    cfg = LearnerConfig()
    learner = Learner(cfg, rng=np.random.default_rng(4), heartbeat=beat)
    assert learner.heartbeat is beat
    req = InstanceRequest(MODEL0, FALLBACK_GAINS, True)
    res = learner.answer(req, data[:1000])
    # Begin and end of the request, the initial and 5 bred generations of identification,
    # the initial and 20 bred generations of tuning.
    assert beat[0] == 2 + (1 + 5) + (1 + 20)
    assert res.ident_history is res.ident.history and res.ident_history.best.shape == (6,)
    size = len(pickle.dumps(learner.get_state()))
    for k in range(1, 30):
        res = learner.answer(InstanceRequest(MODEL0, None, False), data[k : k + 1000])
        assert res.ident_history is not None and res.ident_history.best.shape == (5,)
    assert beat[0] == 29 + 29 * (2 + 5)
    # The engine keeps one instance's history: the state does not grow with the instances.
    assert abs(len(pickle.dumps(learner.get_state())) - size) < 32  # a few counters grow
    assert learner.get_state()["ident"]["ga"]["history_best"].shape == (6,)


def _same(a: InstanceResult, b: InstanceResult) -> None:
    assert a.ident.model == b.ident.model
    assert a.ident.criterion == b.ident.criterion
    assert a.ident.current_criterion == b.ident.current_criterion
    assert (a.tune is None) == (b.tune is None)
    if a.tune is not None and b.tune is not None:
        assert a.tune.gains == b.tune.gains and a.tune.itae == b.tune.itae
        assert a.tune.validation.passed == b.tune.validation.passed


def test_learner_is_deterministic_and_its_state_round_trips(data: np.ndarray) -> None:
    cfg = LearnerConfig()
    a = Learner(cfg, rng=np.random.default_rng(7))
    b = Learner(cfg, rng=np.random.default_rng(7))
    wins = [data[k : k + 1000] for k in (0, 50, 100, 150)]
    for w in wins[:2]:
        _same(
            a.instance(w, model=MODEL0, live_gains=FALLBACK_GAINS, tune=True),
            b.instance(w, model=MODEL0, live_gains=FALLBACK_GAINS, tune=True),
        )
    # Through pickle, as the worker process sends it.
    c = Learner.from_state(pickle.loads(pickle.dumps(a.get_state())))
    assert c.instances == a.instances == 2
    for w in wins[2:]:
        ra = a.instance(w, model=MODEL0, live_gains=FALLBACK_GAINS, tune=True)
        rc = c.instance(w, model=MODEL0, live_gains=FALLBACK_GAINS, tune=True)
        _same(ra, rc)
    other = Learner(cfg, rng=np.random.default_rng(8))
    ro = other.instance(wins[0], model=MODEL0, live_gains=FALLBACK_GAINS, tune=False)
    assert ro.ident.criterion != a.instance(wins[0], model=MODEL0, live_gains=None, tune=False)
    with pytest.raises(ConfigError, match="learner state"):
        Learner.from_state({"format": "evoctl-learner/1"})


def test_learner_follows_a_30_percent_drop_of_kpp() -> None:
    # Closed-loop data from the changed plant; the model in use starts at the nominal one and
    # changes only when the supervisor replaces it (0.5 nat margin), as in a run.
    changed = NOMINAL._replace(K_pp=0.7 * NOMINAL.K_pp)
    true_k11 = from_params(changed).k11
    rows = _rows(15.0, 11, changed)
    learner = Learner(LearnerConfig(), rng=np.random.default_rng(1))
    sup = Supervisor(SupervisorConfig(), model=MODEL0, gains=FALLBACK_GAINS)
    limit = 300  # 3 s of data at one instance per 10 ms: well within 15 s (1500)
    reached = None
    for i in range(limit):
        s = (i * 5) % (rows.shape[0] - 1000)  # the window slides 50 ms per instance
        step = learner.identify(rows[s : s + 1000], model=sup.model)
        sup.on_identification(float(i), step)
        if abs(sup.model.k11 / true_k11 - 1.0) < 0.10:
            reached = i + 1
            break
    assert reached is not None, f"k11 = {sup.model.k11:.3f}, true {true_k11:.3f}"
    print(f"k11 within 10 % after {reached} instances")  # noqa: T201 (shown with -s)


@pytest.mark.slow
def test_learner_process_returns_results_and_survives_a_kill(data: np.ndarray) -> None:
    win = SharedWindow.create(1000)
    try:
        for row in data[:1000]:
            win.push(row)
        proc = LearnerProcess(LearnerConfig(), window_name=win.name, seed=5, hang_timeout=2.0)
        proc.start()
        try:
            # In process, the same seed on the same window gives the same instance.
            ref = Learner(LearnerConfig(), rng=np.random.default_rng(5))
            expected = ref.instance(data[:1000], model=MODEL0, live_gains=FALLBACK_GAINS, tune=True)
            proc.request(model=MODEL0, live_gains=FALLBACK_GAINS, tune=True)
            res = _wait(proc)
            _same(res, expected)
            assert proc.check(0.0) is None
            with pytest.raises(ConfigError, match="pending"):
                proc.request(model=MODEL0, live_gains=None, tune=False)
                proc.request(model=MODEL0, live_gains=None, tune=False)
            _wait(proc)

            old_pid = proc.pid
            proc.request(model=MODEL0, live_gains=FALLBACK_GAINS, tune=False)
            proc.kill()
            assert proc.check(1.0) == "crashed"
            assert proc.restarts == 1 and proc.pid != old_pid
            res = _wait(proc)  # the request in flight was sent again
            assert res.ident.criterion < 0
            # The restarted worker continued from the state of the last result.
            state = proc.state
            assert state is not None and state["instances"] == 3
        finally:
            proc.stop()
        assert proc.pid is None
    finally:
        win.close()
        win.unlink()


@pytest.mark.slow
def test_learner_process_restarts_a_hung_worker(data: np.ndarray) -> None:
    win = SharedWindow.create(1000)
    try:
        for row in data[:1000]:
            win.push(row)
        proc = LearnerProcess(LearnerConfig(), window_name=win.name, seed=1, hang_timeout=2.0)
        proc.start()
        try:
            pid = proc.pid
            assert pid is not None
            os.kill(pid, signal.SIGSTOP)
            assert proc.check(10.0) is None and proc.check(20.0) is None  # idle: not watched
            proc.request(model=MODEL0, live_gains=None, tune=False)  # it cannot answer
            assert proc.check(30.0) is None  # first look at the (frozen) heartbeat
            assert proc.check(31.5) is None  # frozen for 1.5 s < 2 s
            assert proc.check(32.5) == "hung"
            assert _wait(proc).tune is None  # the restarted worker answers it
        finally:
            proc.stop()
    finally:
        win.close()
        win.unlink()


def _wait(proc: LearnerProcess, polls: int = 2000) -> InstanceResult:
    """Poll (bounded count, 10 ms apart) until the pending request's result arrives."""
    for _ in range(polls):
        res = proc.poll()
        if res is not None:
            return res
        assert proc.last_error is None, proc.last_error
        time.sleep(0.01)
    raise AssertionError("no result from the learner process")


def test_restart_policy_backs_off_and_is_bounded() -> None:
    from evoctl.runtime.learner import RestartPolicy

    p = RestartPolicy(backoff=0.5, backoff_max=3.0, max_restarts=4)
    assert [p.delay(k) for k in (1, 2, 3, 4, 5)] == [0.5, 1.0, 2.0, 3.0, 3.0]
    with pytest.raises(ConfigError):
        RestartPolicy(hang_timeout=0.0)


@pytest.mark.slow  # starts, stops and restarts a worker process
def test_a_busy_learner_is_not_hung_but_a_stopped_one_is(data: np.ndarray) -> None:
    """The heartbeat comes from the worker whatever it computes; time is injected (``now``)."""
    from evoctl.runtime.learner import InstanceRequest, RestartPolicy

    win = SharedWindow.create(1000)
    try:
        for row in data[:1000]:
            win.push(row)
        policy = RestartPolicy(hang_timeout=2.0, backoff=0.0, max_restarts=1)
        # A budget 40 times Table 1's: an instance takes far longer than the wall time below.
        proc = LearnerProcess(LearnerConfig(budget_scale=40.0), window_name=win.name, seed=2,
                              policy=policy)  # fmt: skip
        proc.start()
        try:
            proc.submit(InstanceRequest(MODEL0, FALLBACK_GAINS, True), data[:1000], 0.0)
            now = 0.0
            beats = proc._heartbeat[0]
            deadline = time.monotonic() + 120.0  # bounded: the instance starts (first beat)
            while proc._heartbeat[0] == beats and time.monotonic() < deadline:
                time.sleep(0.01)
            assert proc._heartbeat[0] != beats, "the worker never started the instance"
            for _ in range(5):  # each look 10 s later on the injected clock: beats moved
                beats = proc._heartbeat[0]  # read after the last look: a beat it has not seen
                deadline = time.monotonic() + 120.0  # bounded wait for the next real beat
                while proc._heartbeat[0] == beats and time.monotonic() < deadline:
                    time.sleep(0.01)
                now += 10.0
                assert proc.watch(now) is None
            assert proc.busy and proc.restarts == 0
            pid = proc.pid
            assert pid is not None
            os.kill(pid, signal.SIGSTOP)  # a stopped worker beats no more
            incident = proc.watch(now + 10.0) or proc.watch(now + 20.0)
            assert incident is not None and incident.kind == "learner_restarted"
            assert incident.details["cause"] == "hung"
            for _ in range(3000):  # bounded: the restart runs on its own thread
                if not proc.restarting:
                    break
                time.sleep(0.01)
            assert proc.pid != pid
            proc.kill()  # the limit (1 restart) is reached: the learner is given up
            gave_up = proc.watch(now + 30.0)
            assert gave_up is not None and gave_up.kind == "learner_given_up"
            assert proc.gave_up and not proc.busy
            assert proc.watch(now + 40.0) is None  # said once
        finally:
            proc.stop()
    finally:
        win.close()
        win.unlink()


def test_in_process_backend_hands_over_after_the_modelled_latency(data: np.ndarray) -> None:
    from evoctl.runtime.learner import InProcessLearner, InstanceRequest, Rating, RatingRequest

    backend = InProcessLearner(
        Learner(LearnerConfig(), rng=np.random.default_rng(0)), compute_latency=0.05
    )
    backend.submit(InstanceRequest(MODEL0, None, False), data[:1000], 10.0)
    assert backend.busy and backend.poll(10.04) is None
    res = backend.poll(10.05)
    assert isinstance(res, InstanceResult) and res.data is not None
    np.testing.assert_array_equal(res.data, data[:1000])  # the window it was computed on
    backend.submit(RatingRequest(MODEL0), data[:1000], 11.0)
    rating = backend.poll(11.05)
    assert isinstance(rating, Rating) and rating.criterion == pytest.approx(
        Learner(LearnerConfig(), rng=np.random.default_rng(0)).rate(data[:1000], MODEL0).criterion
    )


def test_the_inbox_never_waits_for_the_rest_of_a_message() -> None:
    """A message written in parts is taken only once complete; reading never blocks."""
    import multiprocessing

    from evoctl.runtime.learner import _Inbox

    parent, child = multiprocessing.Pipe(duplex=True)
    try:
        inbox = _Inbox(parent)
        big = ("result", 7, np.arange(40_000.0), None)  # 320 kB: more than a socket buffer
        import pickle
        import struct

        payload = pickle.dumps(big)
        frame = struct.pack("!i", len(payload)) + payload
        fd = child.fileno()
        half = len(frame) // 2
        sent = 0
        while sent < half:  # the first half, in chunks the socket buffer always takes
            sent += os.write(fd, frame[sent : min(half, sent + 16384)])
            inbox.pull()
        assert not inbox.messages  # incomplete: nothing taken, and pull() returned
        while sent < len(frame):
            sent += os.write(fd, frame[sent : sent + 16384])
            inbox.pull()
        inbox.pull()
        (msg,) = inbox.messages
        assert msg[0] == "result" and msg[1] == 7
        np.testing.assert_array_equal(msg[2], big[2])
        child.close()
        with pytest.raises(EOFError):
            inbox.pull()
    finally:
        parent.close()


def test_rating_is_the_criterion_of_the_prepared_window(data: np.ndarray) -> None:
    """The learner's rating: eq. 5 as the public, checked functions give it, to the last bit."""
    from evoctl.ident.criterion import criterion_batch, prepare_window

    learner = Learner(LearnerConfig(), rng=np.random.default_rng(0))
    other = from_params(get_params(K_pp=0.15, B_y=0.4))
    for k, model in ((0, MODEL0), (300, other), (700, MODEL0)):
        w = data[k : k + 1000]
        if k == 300:
            learner.instance(w, model=MODEL0, live_gains=None, tune=False)  # a store in use
        want = criterion_batch(
            prepare_window(w[:, 1:3], w[:, 3:5], 0.01), np.array([tuple(model)])
        )[0]
        got = learner.rate(w, model)
        assert got.criterion == float(want)
        assert got.window == (float(w[0, 0]), float(w[-1, 0]))
    bad = data[:1000].copy()
    bad[500, 3] = np.nan
    with pytest.raises(ConfigError, match="non-finite"):
        learner.rate(bad, MODEL0)
