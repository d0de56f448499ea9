"""evoctl: real-time genetic identification and adaptive control of a 2 DOF helicopter.

The dual-stage genetic strategy of Tan, Cheong and Peng: a genetic identification loop evolves a
linear model of the plant from live data, a genetic control-tuning loop evolves decoupled PID gains
on that model, and a supervisor decides when either runs and which gains go live.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("evoctl")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = ["__version__"]
