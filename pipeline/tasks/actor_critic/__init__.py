"""6-DoF grasping by an actor-critic (thesis 5.3): its losses, labels, training, critic
probe, controller and report."""
