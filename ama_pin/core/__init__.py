"""The foundation every layer stands on: errors, typed TOML reading, the layer contracts
(protocols), atomic files, where files live (resources), the artifact store (cache), progress
bars, POSIX signals (interrupts), BLAS threads, the firmware's fixed-point packing and filter
(signals) and the RBF network both layers use. Imports nothing else of ama-pin."""

__all__ = ["cache", "config", "errors", "interrupts", "io", "progress", "protocols", "rbf",
           "resources", "rms", "signals", "staging", "threads", "verdict"]
