"""Grasping and shifting (thesis 5.4): shift labels, the shift network's training, the
combined grasp/shift controller, its evaluation records and report."""
