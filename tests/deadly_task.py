"""A study task that kills the process running it for one case (test_hostile_input_2.py)."""

import os
from dataclasses import dataclass

POISON = 2


@dataclass(frozen=True)
class Case:
    n: int

    def inputs(self) -> dict:
        return {"n": self.n}


def run(case: Case) -> dict:
    if case.n == POISON:
        os._exit(1)  # as a segfault or the worker's memory limit would end it
    return {"n": case.n, "value": case.n**2}


def harmless(case: Case) -> dict:
    """The same rows without the poison: a rerun that resumes a study killed half-way."""
    return {"n": case.n, "value": case.n**2}
