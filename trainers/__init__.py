"""Trainers of the dual-arm controllers (one file per method)."""
