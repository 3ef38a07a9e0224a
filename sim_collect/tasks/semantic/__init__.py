"""The simulator's side of semantic grasping (thesis 5.5): the collection loop and the
closed-loop trials."""
