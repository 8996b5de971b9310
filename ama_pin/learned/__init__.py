"""Learned and identified parts of the arm: identification of the dynamic parameters from logs."""

__all__ = ["identify"]
