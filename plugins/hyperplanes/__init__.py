"""Hyperplane backends: classifiers that separate robot and obstacle vertices."""
