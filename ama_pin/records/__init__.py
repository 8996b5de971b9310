"""The records of a run and their file formats: the output folder (time series, metrics), the
MCAP log and its channels."""

__all__ = ["log_channels", "mcap_log", "outputs", "run_log"]
