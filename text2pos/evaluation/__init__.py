"""Evaluation: predictions of the full pipeline and its ablations, the paper's metrics,
report and figures."""
