"""The simulator's side of pick-and-place (thesis 5.6): the collection loop, its policies,
the pose-error measurement and the closed-loop trials."""
