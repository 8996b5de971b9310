"""Visualisation: meshcat scene and HTML export (optional import), matplotlib figures."""
