"""Executors: where the cases of a study run."""
