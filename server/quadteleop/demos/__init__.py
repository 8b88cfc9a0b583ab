"""Demonstrations: takes, pairs, their CSV formats and the scripted expert.

See :mod:`quadteleop.demos.formats` for the formats and
:mod:`quadteleop.demos.expert` for the synthetic expert.
"""

from .expert import MANOEUVRES, ExpertStyle, expert_response, make_manoeuvre, synth_pairs
from .formats import (
    COMMAND_HEADER,
    DT_S,
    PAIR_HEADER,
    SAMPLE_RATE_HZ,
    FormatError,
    Pair,
    Take,
    collect_pair_files,
    read_command_csv,
    read_pair_csv,
    write_command_csv,
    write_pair_csv,
)

__all__ = [
    "COMMAND_HEADER",
    "DT_S",
    "MANOEUVRES",
    "PAIR_HEADER",
    "SAMPLE_RATE_HZ",
    "ExpertStyle",
    "FormatError",
    "Pair",
    "Take",
    "collect_pair_files",
    "expert_response",
    "make_manoeuvre",
    "read_command_csv",
    "read_pair_csv",
    "synth_pairs",
    "write_command_csv",
    "write_pair_csv",
]
