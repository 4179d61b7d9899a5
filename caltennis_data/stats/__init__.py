"""Dataset statistics and model-failure analysis (the paper's statistics section and appendix)."""

from caltennis_data.stats.articulation import RANGE_OF_MOTION_DEG, articulation, joint_angles
from caltennis_data.stats.failure import FailureAnalysis, analyze_failures, failure_labels
from caltennis_data.stats.pose_space import PoseSpace, PoseSpaceMetrics, pose_space_metrics

__all__ = [
    "RANGE_OF_MOTION_DEG", "articulation", "joint_angles",
    "FailureAnalysis", "analyze_failures", "failure_labels",
    "PoseSpace", "PoseSpaceMetrics", "pose_space_metrics",
]
