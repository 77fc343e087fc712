"""Tuning: observer gains, rate filter, gate, debounce and thresholds from labeled logs.

Public API
----------
SearchSpace, Candidate, GateChoice, enumerate_candidates   the search space
TuneLog, make_tune_log, read_tune_log                     labeled logs with model terms
log_statistics, score_candidates, window_detection        the search on cached terms
CriterionLevels                                           thresholds and quiet maxima per criterion
exact_metrics                                             figures as ``arcollide evaluate``
TuneOptions, TuneResult, tune_logs, tune_files, write_result   end to end
format_summary                                            the printed summary
"""

from arcollide.tune.data import (
    TORQUE_BIN_NAMES,
    TuneLog,
    collision_info,
    make_tune_log,
    read_tune_log,
    torque_bin,
)
from arcollide.tune.run import (
    TuneOptions,
    TuneResult,
    tune_files,
    tune_logs,
    write_result,
)
from arcollide.tune.detector import candidate_config
from arcollide.tune.levels import CriterionLevels
from arcollide.tune.scoring import CandidateScore, exact_metrics, score_candidates, window_detection
from arcollide.tune.statistics import LogStatistics, log_statistics
from arcollide.tune.space import (
    FAMILIES,
    Candidate,
    GateChoice,
    SearchSpace,
    enumerate_candidates,
    parse_list,
)
from arcollide.tune.summary import format_summary

__all__ = [
    "FAMILIES", "TORQUE_BIN_NAMES", "Candidate", "CandidateScore", "CriterionLevels", "GateChoice", "LogStatistics",
    "SearchSpace",
    "TuneLog", "TuneOptions", "TuneResult", "candidate_config", "collision_info", "enumerate_candidates",
    "exact_metrics", "format_summary", "log_statistics", "make_tune_log", "parse_list", "read_tune_log",
    "score_candidates", "torque_bin", "tune_files", "tune_logs", "window_detection", "write_result",
]
