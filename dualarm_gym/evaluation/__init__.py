"""The evaluation: every agent scored the same way, the analytic controllers and learned policies.

One episode runner (:mod:`~dualarm_gym.evaluation.runner`), one set of metrics
(:mod:`~dualarm_gym.evaluation.metrics`, :mod:`~dualarm_gym.evaluation.stats`), one store of
fingerprinted episode files in results folders (:mod:`~dualarm_gym.evaluation.store`), and the
tables and figures (:mod:`~dualarm_gym.evaluation.report`). The paper's experiments are
definitions on top of it (:mod:`dualarm_gym.experiments`); ``dualarm-eval`` is
:mod:`dualarm_gym.cli.evaluate`.
"""

from dualarm_gym.evaluation.metrics import (
    LOG_COLUMNS,
    LOG_HZ,
    METRICS,
    SETTLE_SECONDS,
    episode_metrics,
)
from dualarm_gym.evaluation.runner import Contender, Episode, load_metrics, run_all, run_episode
from dualarm_gym.evaluation.stats import bootstrap_ci, mean_ci
from dualarm_gym.evaluation.store import LOCK_FILE, RESULT_KINDS, fingerprint, results_folder, write_results

__all__ = [
    "LOCK_FILE",
    "LOG_COLUMNS",
    "LOG_HZ",
    "METRICS",
    "RESULT_KINDS",
    "SETTLE_SECONDS",
    "Contender",
    "Episode",
    "bootstrap_ci",
    "episode_metrics",
    "fingerprint",
    "load_metrics",
    "mean_ci",
    "results_folder",
    "run_all",
    "run_episode",
    "write_results",
]
