"""The real-coded genetic algorithm engine of evoctl.

Engine
------
evolve            -- minimise a batch fitness over a box in one call
GeneticAlgorithm  -- the same, stepped by ask/tell; inject, get_state/from_state
EvolveResult      -- x, fun, history, nfev, nit, elapsed, message, population
GenerationInfo    -- what terminations and progress callbacks see each generation
History           -- best and mean fitness per generation
Individual        -- genes and fitness

Termination (compose with ``|`` and ``&``)
------------------------------------------
MaxGenerations, MaxEvaluations, TargetFitness, Stall, TimeBudget, AnyOf, AllOf, Termination

Compiled loops and heartbeat
----------------------------
evoctl.ga.compiled  -- static_loop specialises the compiled generation loop of a static fitness
                       to its kernels at import; CompiledGA runs it with the engine's draws.
evoctl.ga.heartbeat -- the int64 counter every generation loop increments per generation.

Operators
---------
evoctl.ga.operators -- checked operators one by one: binary tournament, BLX-alpha crossover,
                       uniform mutation, reflection into the bounds, one generation step.
"""

from evoctl.ga.engine import AskTellError, FitnessFunction, GeneticAlgorithm, evolve
from evoctl.ga.result import EvolveResult, GenerationInfo, History, Individual
from evoctl.ga.termination import (
    AllOf,
    AnyOf,
    MaxEvaluations,
    MaxGenerations,
    Stall,
    TargetFitness,
    Termination,
    TimeBudget,
)

__all__ = [
    "AllOf",
    "AnyOf",
    "AskTellError",
    "EvolveResult",
    "FitnessFunction",
    "GenerationInfo",
    "GeneticAlgorithm",
    "History",
    "Individual",
    "MaxEvaluations",
    "MaxGenerations",
    "Stall",
    "TargetFitness",
    "Termination",
    "TimeBudget",
    "evolve",
]
