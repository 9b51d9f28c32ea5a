"""Evaluation: scores, baselines, the paper's tables, reports, label evaluation, model cards."""
