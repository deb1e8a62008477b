"""Pose estimation on full depth frames, evaluation reports and ONNX export."""

from infer.estimator import Estimate, PoseEstimator

__all__ = ["Estimate", "PoseEstimator"]
