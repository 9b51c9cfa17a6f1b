"""A run's files, its label, and the metrics computed from what it recorded."""
