"""Synthetic whip-cracking sessions: QTM-format exports generated from the whip model."""
