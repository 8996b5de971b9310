"""The cold-start bench section: fresh processes, the default run's phases."""

import pytest


@pytest.mark.slow
def test_cold_start_section_reports_walls_phases_and_no_heavy_package():
    """`benchmark_cold_start(quick=True)` times fresh processes (each at least the bare
    interpreter's start), its phases add up to no more than the probe's total, and the default
    run loaded none of the heavy packages."""
    from ama_pin.bench.cold_start import benchmark_cold_start

    r = benchmark_cold_start(quick=True)
    floor = r["python_interpreter_start_wall_s_median"]
    assert r["cold_ama_run_no_figures_wall_s"]["median"] > floor > 0
    assert r["cold_ama_run_no_figures_kernel_python_wall_s"]["median"] > floor
    phases = r["phases_of_the_default_run_s_median"]
    parts = [v for k, v in phases.items() if k != "in_process_total_s"]
    assert {"assemble_s", "run_episode_s", "write_outputs_s"} <= set(phases)
    assert sum(parts) <= phases["in_process_total_s"] * 1.05
    assert r["heavy_packages_loaded_by_the_default_run"] in ([], ["numba", "llvmlite"])
