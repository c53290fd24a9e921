"""Transcriptions: from the continuous OCP to an NLP."""
