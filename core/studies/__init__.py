"""Comparative studies: a definition (base × grid × variants), running it into a folder, its table, its report.

Only the CLI and users who script studies import this package; a solve never does.

>>> from sephyr.studies import load_study, run_study, make_report, read_results   # doctest: +SKIP
"""

from __future__ import annotations

from .definition import Case, Study, case_id, load_study
from .folder import read_results
from .report import make_report
from .running import make_executor, run_case, run_study
from .table import ResultsTable

__all__ = [
    "Case",
    "ResultsTable",
    "Study",
    "case_id",
    "load_study",
    "make_executor",
    "make_report",
    "read_results",
    "run_case",
    "run_study",
]
