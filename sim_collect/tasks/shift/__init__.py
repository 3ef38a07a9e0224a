"""The simulator's side of grasping and shifting (thesis 5.4): the collection loop, its
policies, the shift oracle and the closed-loop trials."""
