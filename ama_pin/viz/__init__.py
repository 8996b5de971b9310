"""Visualisation: meshcat scene and HTML export (meshcat imported lazily), matplotlib figures."""

__all__ = ["arm_figure", "excitation_plot", "live", "live_feed", "meshcat_server", "plots",
           "run_view", "scene", "singular_plots", "snapshot"]
