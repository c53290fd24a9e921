"""Scenarios: start, goal and obstacles."""
