"""Evaluation of recorded flights: estimator errors, latency, tracking and control statistics."""
