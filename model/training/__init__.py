"""Training, baselines, evaluation metrics and the report."""
