"""Evaluation reports: metrics JSON, Markdown and PNG figures, written atomically."""
