"""Programs built on ama-pin's public API: the paper's tables, the model-accuracy study and the
benchmarks. Run them from the repository root, e.g. ``python -m apps.paper_tables``.

The library never imports this package (tests/test_layers.py checks it).
"""

__all__ = ["paper_tables", "ship_weights", "model_accuracy", "ik_benchmark"]
