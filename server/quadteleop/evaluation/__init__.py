"""Stability evaluation: does the command filter keep manoeuvres stable?

Replays novice manoeuvres in the simulator through the whole control loop for each command
source (raw novice, learned filter, classic smoother, scripted expert) and measures falls,
roll and pitch, torques, body acceleration, foot slip and time to the target speed.

Example::

    >>> from quadteleop.evaluation import run_suite, summarise
    >>> results = run_suite("paper", ["raw", "learned", "smoother", "expert"])
    >>> print(summarise(results).markdown())
"""

from .metrics import run_metrics, time_to_target
from .report import SummaryTable, check_claims, summarise, write_report
from .runner import DEFAULT_SOURCES, SOURCES, make_filter, run_suite, simulate
from .suites import SUITES, Case, get_suite, manoeuvre_case, paper_suite, random_suite, tiny_suite

__all__ = [
    "DEFAULT_SOURCES",
    "SOURCES",
    "SUITES",
    "Case",
    "SummaryTable",
    "check_claims",
    "get_suite",
    "make_filter",
    "manoeuvre_case",
    "paper_suite",
    "random_suite",
    "run_metrics",
    "run_suite",
    "simulate",
    "summarise",
    "time_to_target",
    "tiny_suite",
    "write_report",
]
