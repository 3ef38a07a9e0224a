"""The inference engines every controller shares: backends and evaluation plans."""
