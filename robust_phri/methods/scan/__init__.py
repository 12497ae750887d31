"""Designs evaluated one by one, as tables, over a whole grid, and stability boundaries.

Sub-modules: :mod:`.evaluate` (single designs and tables), :mod:`.grid` (the
grid scan and its columns), :mod:`.boundary` (D-decomposition boundaries),
:mod:`.fingerprint` (the identity of a scan's chunks), :mod:`.runners`
(serial, process and Dask execution of chunks, which know no domain type and
keep finished chunks in a :class:`~.runners.ChunkStore` they are given).
"""

from .boundary import stability_boundary
from .evaluate import Evaluation, evaluate, evaluate_table
from .grid import SCAN_COLUMNS, evaluate_chunk, parameter_grid, scan, scan_columns

__all__ = ["Evaluation", "evaluate", "evaluate_table", "parameter_grid", "scan", "scan_columns", "SCAN_COLUMNS",
           "stability_boundary", "evaluate_chunk"]
