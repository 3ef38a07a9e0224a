"""Training of the networks from tuples and labels (thesis sections 3.6 and 5.1.3)."""

from pipeline.training.config import TrainGraspConfig
from pipeline.training.grasp import train_grasp

__all__ = ["TrainGraspConfig", "train_grasp"]
