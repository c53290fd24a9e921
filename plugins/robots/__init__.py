"""Robots: dynamics, cost and collision primitives."""
