"""Formulations: how collision avoidance enters the NLP."""
