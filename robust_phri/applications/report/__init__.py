"""Comparison report of the structures of a problem: fronts, maps, selection, reproduction.

One concept per module, computation separate from rendering:

:mod:`.comparison`
    :func:`compare`: grid baselines, ε-fronts, stability boundaries (the
    expensive part; no I/O) into a :class:`Comparison`.
:mod:`.selection`, :mod:`.fair_comparison`, :mod:`.maps`, :mod:`.problem_tables`, :mod:`.box`, :mod:`.order`, :mod:`.experiment`, :mod:`.reproduction`
    The tables of each part: selection rules applied to the fronts, the
    fair-comparison tables, the maps' slices and boundaries, the problem as
    tables, corners vs the exact box, the optimal order, the virtual
    experiment, the reproduction check.
:mod:`.figure_data`, :mod:`.figures`
    The data and caption of every figure, and its drawing (matplotlib
    figures on their own canvas; no global backend).
:mod:`.compute`
    :func:`~.compute.compute_report`: all of the above into one
    :class:`~.compute.ReportData`.
:mod:`.stored`, :mod:`.stored_parts`
    What an earlier report left in the output folder, reused when its
    fingerprint matches.
:mod:`.sections`, :mod:`.document`, :mod:`.build`
    One ``render`` function per section, listed in
    :data:`~.sections.SECTIONS`; the Markdown/HTML writer; the driver
    :func:`build_report`.

The settings are the problem's ``[report]`` table, validated (and every file
it names read) by :func:`~robust_phri.methods.problem.report.validate_report_settings`
before any computation (see :mod:`robust_phri.methods.problem.report`).

:func:`write_report` writes under its output folder:

``report.md`` / ``report.html``
    The same content; the HTML embeds the PNGs (base64), so it is self-contained.
``figures/*.png``
    Every figure of the report.
``data/*.csv``
    Every table of the report exactly as shown (rounded to 4 significant
    digits in the text, full precision in the CSV) and the data behind every
    figure (the maps' data is each structure's ``grid.parquet``).
``<structure>/``
    ``grid.parquet``, ``front_grid.csv``, ``front_weighted_sum.csv`` (the
    baseline, :mod:`robust_phri.methods.studies.baseline`) and ``front_epsilon.csv``.
``summary.csv``
    One row per structure (:mod:`robust_phri.applications.study`), also of
    a partial store ("missing" rows).
``results.json``, ``studies/*.json``
    The fingerprints of the scans and ε-fronts (:mod:`.stored`), and the
    stability boundaries, the optimal-order study and the box comparison
    with theirs (:mod:`.stored_parts`): what a later ``compare`` of the same
    problem reuses instead of computing.

Robustness: a section (or figure) that fails is named in the report with its
one-line reason and listed under "Failures"; the other sections and every
computed file are still written.  Maps of structures with more than two
parameters are 2-D slices through the selected (else the most robust) grid
design, stated in the caption.  A structure without a stable grid design is
a stated result.

A plant given as frequency-response data (:mod:`robust_phri.model.frd`): every
section needs only P(jω) and is computed from the data, except the plant
table (the data's file, range, RHP poles and interpolation instead of G, H
and their delays) and the virtual experiment, which is marked skipped (no
time-domain model; :func:`robust_phri.methods.simulation.no_time_domain_model`).

Which front the tables use: the selection is applied to the grid front
(the non-dominated stable grid points: the paper's tables come from its
grid) *and* to the ε-front; both are shown, the grid front first.  The
weights w are those at which the paper's weighted-sum scan picks the
selected grid design (:func:`robust_phri.methods.fronts.selection.weight_of_design`).
"""

from __future__ import annotations

from ...methods.problem.report import check_n_levels, validate_report_settings
from .box import box_comparison
from .build import build_report, outcome_messages, write_report
from .comparison import compare
from .results import Comparison
from .compute import ReportData, compute_report
from .experiment import virtual_experiment, virtual_experiment_verdicts
from .fair_comparison import comparison_tables
from .maps import map_tables
from .order import order_levels
from .problem_tables import problem_tables, settings_table
from .reproduction import reproduction_table
from .sections import SECTIONS, Context, Section
from .selection import cutoff_with_reason, scenario_verdicts, selection_table

__all__ = [
    "validate_report_settings", "check_n_levels",
    "Comparison", "compare", "ReportData", "compute_report",
    "selection_table", "scenario_verdicts", "cutoff_with_reason", "comparison_tables", "map_tables",
    "problem_tables", "settings_table", "box_comparison", "order_levels", "virtual_experiment",
    "virtual_experiment_verdicts", "reproduction_table",
    "Section", "Context", "SECTIONS", "build_report", "write_report", "outcome_messages",
]
