"""The foundation every layer stands on: errors, typed TOML reading, the layer contracts
(protocols), atomic files, where files live (resources), the artifact store (cache), progress bars, signals, BLAS threads and
the RBF network both layers use. Imports nothing else of ama-pin."""

__all__ = ["cache", "config", "errors", "interrupts", "io", "progress", "protocols", "rbf", "resources",
           "threads"]
