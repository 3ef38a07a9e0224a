"""The shared training of every task's network (thesis sections 3.6 and 5.1.3): the config,
the windows dataset, the epoch loop, metrics, plots and the training folder. Each task's own
training lives in ``pipeline/tasks/<task>/training.py``."""
