"""Metrics layer: A_ROW geometry, right-of-way violations, headways, episode summaries.

Pure, vectorized NumPy functions over per-step arrays (see :class:`Snapshot`), used alike by
the simulated environments and by the scorer of recorded trajectories:

* :mod:`~socialrow.metrics.geometry` — oriented rectangles and heading-aligned frames;
* :mod:`~socialrow.metrics.arow` — A_ROW boxes (paper eq. 5–7);
* :mod:`~socialrow.metrics.overlap` — broad phase, intersection area, penetration depth;
* :mod:`~socialrow.metrics.violations` — violation events and their attribution;
* :mod:`~socialrow.metrics.headway` — leaders along a lane (and a path of lanes), THW, TTC;
* :mod:`~socialrow.metrics.pet` — conflict zones of crossing lanes, post-encroachment time;
* :mod:`~socialrow.metrics.priority` — who had priority in an event, yield failures;
* :mod:`~socialrow.metrics.kinematics` — yaw rate, lane changes, finite differences;
* :mod:`~socialrow.metrics.recorder` — per-episode accumulation into :class:`EpisodeMetrics`;
* :mod:`~socialrow.metrics.rewards` — the SCE reward terms (eq. 9–13);
* :mod:`~socialrow.metrics.summary` — means and 95% confidence intervals.
"""

from socialrow.metrics.arow import ArowBoxes, ArowConfig, arow_boxes, arow_length
from socialrow.metrics.geometry import footprints, polygon_areas, rectangle_corners, to_frame
from socialrow.metrics.headway import lane_leaders, time_headway, time_to_collision
from socialrow.metrics.kinematics import (
    count_lane_changes,
    finite_difference,
    wrap_angle,
    yaw_rate,
)
from socialrow.metrics.overlap import candidate_pairs, penetration_depth, polygon_overlap_area

# after the core: the scorer builds on it
from socialrow.metrics.readers import TrajectoryError, read_trajectories
from socialrow.metrics.recorder import EPISODE_METRICS_FIELDS, EpisodeMetrics, EpisodeRecorder
from socialrow.metrics.rewards import (
    RewardWeights,
    SpeedTerm,
    comfort_reward,
    row_reward,
    row_rewards,
    safety_reward,
    sce_reward,
    speed_reward,
    terminal_reward,
)
from socialrow.metrics.scoring import ScoreOptions, Scores, score_files, score_trajectories
from socialrow.metrics.snapshot import Snapshot
from socialrow.metrics.summary import mean_ci95, summarize
from socialrow.metrics.violations import StepViolations, ViolationEvent, ViolationTracker

__all__ = [
    "EPISODE_METRICS_FIELDS",
    "ArowBoxes",
    "ArowConfig",
    "EpisodeMetrics",
    "EpisodeRecorder",
    "RewardWeights",
    "ScoreOptions",
    "Scores",
    "Snapshot",
    "SpeedTerm",
    "StepViolations",
    "TrajectoryError",
    "ViolationEvent",
    "ViolationTracker",
    "arow_boxes",
    "arow_length",
    "candidate_pairs",
    "comfort_reward",
    "count_lane_changes",
    "finite_difference",
    "footprints",
    "lane_leaders",
    "mean_ci95",
    "penetration_depth",
    "polygon_areas",
    "polygon_overlap_area",
    "read_trajectories",
    "rectangle_corners",
    "row_reward",
    "row_rewards",
    "safety_reward",
    "sce_reward",
    "score_files",
    "score_trajectories",
    "speed_reward",
    "summarize",
    "terminal_reward",
    "time_headway",
    "time_to_collision",
    "to_frame",
    "wrap_angle",
    "yaw_rate",
]
