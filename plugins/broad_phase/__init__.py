"""Broad-phase backends: exact distances between primitives."""
