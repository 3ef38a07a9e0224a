"""Pick-and-place (thesis 5.6): hindsight labels, the pick-and-place network's training and
samples, the pick-and-place controller, its evaluation records and report."""
