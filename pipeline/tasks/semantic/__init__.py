"""Semantic grasping (thesis 5.5): contrastive labels, object pretraining and the semantic
network's training, the semantic controller, its evaluation records and report."""
