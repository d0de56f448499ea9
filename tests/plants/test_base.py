"""The plant contract, run over every plant implementation and configuration."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from evoctl.plants.base import Plant, PlantContractError, check_plant
from evoctl.plants.heli2dof import Heli2DOF, get_params
from evoctl.plants.sensors import IDEAL_SENSORS, Measurement, SensorConfig

PLANTS: dict[str, Callable[[], Plant]] = {
    "default": lambda: Heli2DOF(),
    "ideal sensors": lambda: Heli2DOF(sensors=IDEAL_SENSORS),
    "noisy sensors": lambda: Heli2DOF(
        sensors=SensorConfig(noise_std=(1e-3, 1e-3)), rng=np.random.default_rng(5)
    ),
    "motor lag": lambda: Heli2DOF(motor_lag_tau=0.05),
    "reidentified": lambda: Heli2DOF(get_params("reidentified")),
    "coarse internal step": lambda: Heli2DOF(dt=5e-3),
}


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_every_plant_keeps_the_contract(name: str) -> None:
    plant = PLANTS[name]()
    assert isinstance(plant, Plant)
    check_plant(plant)
    assert plant.time == 0.0  # left reset


class _NoSaturation(Heli2DOF):
    def step(self, u, duration):  # type: ignore[no-untyped-def]
        # fakes a higher limit: scales what exceeds the pitch limit down only a little
        v_p, v_y = u
        if math.isfinite(v_p) and v_p > 24.0:
            v_p = 24.0 + 1e-9 * v_p
            self._cfg[4] = 1e12
        super().step((v_p, v_y), duration)
        self._cfg[4] = 24.0


class _NaNPassesThrough(Heli2DOF):
    def step(self, u, duration):  # type: ignore[no-untyped-def]
        v_p, v_y = u
        super().step((1.0 if math.isnan(v_p) else v_p, v_y), duration)


class _MeasureHasSideEffects(Heli2DOF):
    def measure(self) -> Measurement:
        self._y[0] += 1e-6  # each reading drifts the next one
        return super().measure()


class _WrongSign(Heli2DOF):
    def step(self, u, duration):  # type: ignore[no-untyped-def]
        v_p, v_y = u
        super().step((v_p, -v_y), duration)


class _NotAPlant:
    def reset(self) -> None:
        return None


@pytest.mark.parametrize(
    ("plant", "rule"),
    [
        (_NoSaturation(), "saturation"),
        (_NaNPassesThrough(), "non-finite input"),
        (_MeasureHasSideEffects(), "measure"),
        (_WrongSign(), "yaw sign"),
        (_NotAPlant(), "protocol"),
    ],
)
def test_contract_catches_broken_plants(plant: object, rule: str) -> None:
    with pytest.raises(PlantContractError, match=rule):
        check_plant(plant)  # type: ignore[arg-type]
