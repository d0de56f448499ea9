"""The ``stuck`` rule under coupled control: the LQR+I fallback flying pushes and steps.

The LQR+I (:mod:`evoctl.control.lqr`) moves the yaw voltage with the pitch states, to cancel the
pitch motor's torque on yaw (``k21 V_p``), and its rate feedback on the quantised encoders makes
the voltages flicker by a few tenths of a volt from one sample to the next. Neither moves the
other axis: the yaw may correctly read one encoder count for 0.5 s while its voltage swings by
more than the rule's 0.5 V. The rule therefore looks at the axis's drive (its own voltage plus
the other motor's, weighted by the model's coupling, low-passed over 20 ms;
:mod:`evoctl.runtime.sensor_guard`). These flights are deterministic fast-mode loops (simulated
clock) on the nominal plant and on units with every constant drawn within +-30 %, with the
default encoder quantisation; each flies from hover with the LQR+I in charge, as after a
hand-over by the supervisor.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from evoctl import signals
from evoctl.clock import SimClock
from evoctl.control.lqr import quanser_lqri
from evoctl.io.faulty import FaultyIO
from evoctl.io.simulated import SimulatedIO
from evoctl.plants.heli2dof import Heli2DOF, HeliParams, get_params, hover_voltages
from evoctl.plants.sensors import ENCODER_SENSORS
from evoctl.runtime.loop import ControlLoop
from evoctl.runtime.scenario import FaultEvent
from evoctl.runtime.sensor_guard import CommandSlewLimiter, GuardConfig, SensorGuard

TS = 0.01
N = 1200  # 12 s: pushes at 2 s and 6 s, pitch set points at 2, 5 and 8 s


def _units(n, seed):
    """``n`` plant units, every nonzero constant (g aside) scaled by a factor in [0.7, 1.3]."""
    rng = np.random.default_rng(seed)
    p = get_params()
    names = [f for f in p._fields if f != "g" and getattr(p, f) != 0.0]
    return [
        p._replace(**{f: getattr(p, f) * rng.uniform(0.7, 1.3) for f in names}) for _ in range(n)
    ]


def _fly(p, design, *, push=0.0, steps=False, excite=False, faults=(), config=None, seed=0):
    """Fly ``p`` from hover with the LQR+I designed for ``design``; return the loop."""
    plant = Heli2DOF(p, sensors=ENCODER_SENSORS)
    clock = SimClock()
    io = SimulatedIO(plant, clock, ts=TS)
    if faults:
        io = FaultyIO(io, faults, clock, seed=seed)
    ctrl = quanser_lqri(design, TS)
    hover = hover_voltages(p)
    ctrl.reset(ctrl.integrators_for((hover.v_pitch, hover.v_yaw)))

    def reference(t):
        if steps and 2.0 <= t < 5.0:
            return (math.radians(8.0), 0.0)
        if steps and 5.0 <= t < 8.0:
            return (math.radians(-8.0), 0.0)
        return (0.0, 0.0)

    excitation = None
    if excite:  # the run's default: PRBS, 0.25 V per axis, bits of 0.1 s
        rng = np.random.default_rng(seed)
        excitation = np.column_stack(
            [signals.prbs(N, amplitude=0.25, rng=rng, clock=10) for _ in range(2)]
        )
    count = [0]

    def hook(_row):
        count[0] += 1
        t = count[0] * TS  # the torque acting over the next sample
        on = 2.0 <= t < 2.5 or 6.0 <= t < 6.5
        plant.apply_disturbance((push if t < 6.0 else -push) if on else 0.0, 0.0)

    guard = SensorGuard(TS, config)
    loop = ControlLoop(
        io,
        ctrl,
        clock,
        Ts=TS,
        reference=reference,
        excitation=excitation,
        guard=guard,
        slew=CommandSlewLimiter(),
        hook=hook,
    )
    plant.reset(theta0=0.0)
    loop.start()
    loop.run(N)
    loop.stop()
    return loop


CASES = [
    (0.4, False, False),  # +0.4 N m pitch pushes for 0.5 s (then -0.4 N m), no excitation
    (-0.4, False, False),
    (0.0, True, False),  # pitch set-point steps +-8 deg
    (0.4, True, False),
    (0.4, False, True),  # with the default excitation
    (0.0, True, True),
]


def _false_latches(units, config=None):
    nominal = get_params()
    out = []
    for k, p in enumerate(units):
        for design in (p, nominal):  # designed for the unit, or for the nominal plant
            for push, steps, excite in CASES:
                loop = _fly(p, design, push=push, steps=steps, excite=excite, config=config)
                if loop.faulted:
                    out.append((k, design is nominal, push, steps, excite, loop.fault_reason))
    return out


def test_the_voltage_alone_latches_a_healthy_plant_under_coupled_control():
    """The reproduction: the rule on the axis voltage, without coupling or low-pass."""
    voltage_only = GuardConfig(stuck_coupling=(0.0, 0.0), stuck_filter_time=1e-4)
    latches = _false_latches([get_params()], voltage_only)
    assert latches, "the voltage-only rule should have latched on the nominal plant"
    assert all("stuck" in why for *_, why in latches)


UNITS: list[HeliParams] = [get_params(), *_units(5, seed=2026)]
"""The nominal plant, then five drawn units; the fast set flies the first two."""


@pytest.mark.parametrize(
    "k",
    [
        0,
        1,
        *(
            pytest.param(k, marks=pytest.mark.slow(reason="3 s of flights per unit"))
            for k in range(2, len(UNITS))
        ),
    ],
)
def test_no_false_latch_under_coupled_control_with_pushes_and_steps(k):
    assert _false_latches([UNITS[k]]) == []


@pytest.mark.parametrize("sensor", ["pitch_sensor", "yaw_sensor"])
@pytest.mark.parametrize("k", [0, 1, 2])
def test_a_stuck_encoder_is_still_caught_under_coupled_control(sensor, k):
    """A frozen encoder at 2 s under the LQR+I with the default excitation latches in 1.5 s."""
    p = [get_params(), *_units(2, seed=7)][k]
    fault = FaultEvent(2.0, sensor, "stuck", 20.0)
    loop = _fly(p, p, excite=True, faults=(fault,))
    assert loop.faulted and f"{sensor} failed rule stuck" in loop.fault_reason
    assert 200 < loop.steps <= 200 + 150  # within 1.5 s of the onset


_PUSHES = """
duration = 30.0
[[events]]
t = 0.0
set = { pitch_ref_deg = 0.0, yaw_ref_deg = 0.0 }
[[events]]
t = 12.0
disturbance = { axis = "pitch", torque = 0.4, duration = 0.5 }
[[events]]
t = 17.0
set = { pitch_ref_deg = 8.0 }
[[events]]
t = 20.0
set = { pitch_ref_deg = 0.0 }
[[events]]
t = 25.0
disturbance = { axis = "pitch", torque = -0.4, duration = 0.5 }
[excitation]
kind = "none"
"""


@pytest.mark.parametrize("seed", [0, 1])
def test_a_run_handed_over_to_the_fallback_flies_pitch_pushes_and_steps(tmp_path, seed):
    """The whole run in fast mode: an envelope of 0.5 deg hands over to the LQR+I at the first
    error beyond it, and it is never handed back. The voltage-only rule latched a healthy
    pitch in both runs (6.8 s and 27.9 s in, seeds 0 and 1)."""
    import tomllib

    from evoctl.record import read_run
    from evoctl.runtime.run import RunOptions, run_experiment
    from evoctl.runtime.scenario import parse_scenario
    from evoctl.runtime.supervisor import SupervisorConfig

    scenario = parse_scenario(tomllib.loads(_PUSHES))
    sup = SupervisorConfig(envelope_deg=(0.5, 0.5), release_s=1e6)
    out = tmp_path / "run"
    summary = run_experiment(RunOptions(scenario=scenario, out=out, seed=seed, supervisor=sup))
    run = read_run(out)
    engaged = [e["t"] for e in run.events if e["kind"] == "fallback_engaged"]
    assert engaged and engaged[0] <= 12.5  # the LQR+I flies (at the latest from the first push)
    assert not [e for e in run.events if e["kind"] == "fault"]
    assert summary["end"]["reason"] == "run complete"
