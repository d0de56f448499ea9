"""A stand-in run for the console's server tests: real channel, link and supervisor, toy plant."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest

from evoctl.console.channel import Channel
from evoctl.control.tune import FALLBACK_GAINS
from evoctl.models import from_params
from evoctl.plants.heli2dof import get_params
from evoctl.record.rundir import COLUMN_INDEX, SAMPLE_COLUMNS
from evoctl.runtime.operator import Budget, ConsoleLink, RunHandles
from evoctl.runtime.supervisor import Supervisor, SupervisorConfig


class FakeLoop:
    Ts = 0.01

    def __init__(self):
        self.row = np.zeros(len(SAMPLE_COLUMNS))
        self.controller = None
        self.excitation_scale = 1.0
        self.steps = 0
        self.overruns = 0
        self.controller_code = 0

    def use_controller(self, controller, code):  # noqa: ANN001
        self.controller = controller
        self.controller_code = code

    def stats(self):
        return SimpleNamespace(period_p50=0.01, jitter_p50=1e-5, jitter_p99=5e-5, jitter_max=1e-4)


class FakeRun:
    """Publishes a sample every ``Ts`` (the pitch follows its reference) and obeys commands."""

    def __init__(self, channel: Channel):
        self.channel = channel
        self.link = ConsoleLink(channel)
        self.loop = FakeLoop()
        self.supervisor = Supervisor(
            SupervisorConfig(), model=from_params(get_params()), gains=FALLBACK_GAINS
        )
        self.ref = self.link.reference(lambda t: (0.0, 0.0))
        self.link.bind(
            RunHandles(
                loop=self.loop,
                supervisor=self.supervisor,
                to_pid=lambda: None,
                to_fallback=lambda: None,
                event=lambda t, k, r, d: self.link.event(t, k, r, d),
                has_excitation=True,
                budget=Budget(5, 20),
            )
        )
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        k = 0
        while not self.stop.is_set():
            t = k * self.loop.Ts
            row = self.loop.row
            p, y = self.ref(t)
            row[COLUMN_INDEX["t"]] = t
            row[COLUMN_INDEX["pitch_ref"]] = p
            row[COLUMN_INDEX["yaw_ref"]] = y
            row[COLUMN_INDEX["pitch"]] = p
            row[COLUMN_INDEX["yaw"]] = y
            volts = 0.0 if self.link.stopped else 10.0
            row[COLUMN_INDEX["v_pitch"]] = volts
            self.link.sample(row)
            self.loop.steps += 1
            self.link.poll(t)
            self.link.status(t, t)
            k += 1
            time.sleep(self.loop.Ts)


@pytest.fixture
def fake_run():
    channel = Channel.create()
    run = FakeRun(channel)
    run.thread.start()
    yield run
    run.stop.set()
    run.thread.join(5)
    channel.close()
