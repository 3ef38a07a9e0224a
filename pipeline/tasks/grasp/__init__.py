"""Planar grasping (thesis chapter 4): grasp labels, the grasp network's training, its
evaluation records and report. The controller is the shared :mod:`pipeline.controller`."""
