"""Problems: a picklable :class:`Problem` value, built from TOML or in Python.

:mod:`.value` (the problem value and its parts), :mod:`.parse` (TOML →
Problem, with one-line :class:`ProblemError` messages naming the field),
:mod:`.limits` (the largest values accepted and the memory budget),
:mod:`.published` (the report's published-values file), :mod:`.fields`
(field paths and message helpers), :mod:`.simulation` (the ``[simulation]``
settings).
"""

from .limits import (EPSILON_START_POINTS, MAX_LEVELS, MAX_LIST, MAX_MAGNITUDE, MIN_MAGNITUDE, SCAN_CHUNK_SIZE,
                     memory_budget, memory_message)
from .parse import load_problem, parse_problem
from .published import read_published
from .value import Problem, ProblemError, RobustnessSettings, StructureSpec

__all__ = ["Problem", "StructureSpec", "RobustnessSettings", "ProblemError", "load_problem", "parse_problem",
           "read_published", "MAX_LEVELS", "MAX_LIST", "MAX_MAGNITUDE", "MIN_MAGNITUDE", "SCAN_CHUNK_SIZE",
           "EPSILON_START_POINTS", "memory_budget", "memory_message"]
