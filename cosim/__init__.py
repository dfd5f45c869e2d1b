"""mastsway's co-simulation masters, studies and command line.

The public Python API is :func:`simulate` (:mod:`cosim.api`): a variant run
for a scenario given in units, the same as ``cosim run``. It is imported on
first use, so that ``python -m cosim`` starts without it.
"""

from __future__ import annotations

__all__ = ["Scenario", "simulate"]


def __getattr__(name: str):
    if name == "simulate":
        from .api import simulate

        return simulate
    if name == "Scenario":
        from .scenarios import Scenario

        return Scenario
    raise AttributeError(f"module 'cosim' has no attribute {name!r}")
