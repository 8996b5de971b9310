"""Simulation: Pinocchio plant (with drone base motion), disturbances, scenarios, SimBackend."""
