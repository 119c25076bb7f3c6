"""The gait-stability cost of thesis Sec. 5.1, for simulated and real trial logs alike.

* :func:`log_integral` / :func:`feedback_integral`: ``int |e_P| dt`` of one plane, e_P recomputed from the
  measured and expected fused angles with the controller's own filters, on the 100 Hz grid;
* :func:`trial_cost`: ``J = int |e_P| dt + nu(theta)`` (5.7, 5.8);
* :func:`penalty` / :class:`Penalty`: nu(theta) (5.6);
* :func:`averaged_cost`: N-trial mean or median plus the penalty once (5.1, 5.9, 5.10);
* :func:`j_max`, :func:`clip_cost`: the clip for falls (5.11, 5.12);
* :func:`read_log`: the real-robot log format (``docs/real-log-format.md``).
"""

from mfgait.cost.aggregate import AVERAGES, average_trials, averaged_cost, clip_cost, j_max
from mfgait.cost.feedback_cost import (
    PLANES,
    feedback_integral,
    integral_abs,
    log_feedback,
    log_integral,
    plane_angle,
    proportional_feedback,
    resample_to_grid,
    trial_cost,
)
from mfgait.cost.logfile import log_file_integral, read_log
from mfgait.cost.penalty import Penalty, penalty

__all__ = [
    "AVERAGES",
    "PLANES",
    "Penalty",
    "average_trials",
    "averaged_cost",
    "clip_cost",
    "feedback_integral",
    "integral_abs",
    "j_max",
    "log_feedback",
    "log_file_integral",
    "log_integral",
    "penalty",
    "plane_angle",
    "proportional_feedback",
    "read_log",
    "resample_to_grid",
    "trial_cost",
]
