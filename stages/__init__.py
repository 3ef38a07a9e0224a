"""Thin command-line entry points, one per DVC stage (see ``dvc.yaml``)."""
