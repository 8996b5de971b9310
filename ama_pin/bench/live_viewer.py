"""Does the live viewer cost the control loop a deadline? Loop timing with and without it.

The standard scenario (MPC + RBF, seed 0) runs at 100 Hz on the CAN backend over the virtual bus
with the motor emulator (``--backend can --interface virtual --emulate``), alternately without
and with the live viewer fed by the loop's observer (and, when Chromium and Playwright are
there, a headless browser showing both pages, as an operator would). Runs alternate off / on
in one process, so the machine's load falls on both alike. Reported per condition: the median
over runs of the period error's median and p99 [µs] (sample sent − deadline), the deadline
misses, and the viewer's dropped records.

    ama bench --only viz        # or: benchmark_live_viewer(repeats=3)
"""

from __future__ import annotations

import itertools
import os
import threading
from contextlib import ExitStack

import numpy as np

from ama_pin.core.errors import RunFailed
from ama_pin.hardware.factory import make_can_backend
from ama_pin.experiment.setup import make_plant
from ama_pin.experiment.assemble import assemble
from ama_pin.experiment.episode import run_episode
from ama_pin.experiment.scenario import load_scenario
from ama_pin.viz.live import LiveViewer, setup_for_run
from ama_pin.viz.snapshot import CHROMIUM, CHROMIUM_FLAGS

__all__ = ["benchmark_live_viewer"]

_channels = itertools.count()
BENCH_STALE_PERIODS = 50.0  # timing is measured, not fault detection: run through stalls


def _browser(stack: ExitStack):
    """A headless Chromium (None when Playwright or the browser is missing)."""
    if not os.path.exists(CHROMIUM):
        return None
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return None
    playwright = stack.enter_context(sync_playwright())
    browser = playwright.chromium.launch(executable_path=CHROMIUM, args=list(CHROMIUM_FLAGS))
    stack.callback(browser.close)
    return browser


def _one_run(scenario, controller: str, seed: int, viewer: bool, browser) -> dict:
    plant = make_plant(scenario, seed)
    noise = scenario.noise
    backend = make_can_backend(None, "virtual", f"bench-viz-{os.getpid()}-{next(_channels)}",
                               scenario.control_period_s, True, plant,
                               encoder_noise=(noise.q_sigma_rad, noise.dq_sigma_rad_s),
                               seed=seed, install_sigterm=False,
                               stale_after_periods=BENCH_STALE_PERIODS)
    with ExitStack() as stack:
        live = None
        run = assemble(scenario, controller, seed, backend=backend, plant=plant)
        if viewer:
            setup = setup_for_run(run, title="bench",
                                  wait_for_browser_s=30.0 if browser is not None else 0.0)
            live = stack.enter_context(LiveViewer(setup, out=lambda text: None))
            if browser is None:
                live.wait_ready()
            else:
                pages = [browser.new_page(viewport={"width": 640, "height": 480})
                         for _ in range(2)]
                for page in pages:
                    stack.callback(page.close)
                _open_pages(live, pages)
        try:
            log = run_episode(run, observer=None if live is None else live.observer).log
        except RunFailed as exc:  # a safety stop under load is a result to report
            log = exc.log
        info = live.info() if live is not None else {}
    stats = log.backend_stats
    return {"period_error_median_us": stats["period_error"]["median_us"],
            "period_error_p99_us": stats["period_error"]["p99_us"],
            "period_error_max_us": stats["period_error"]["max_us"],
            "deadline_misses": stats["deadline_misses"], "cycles": stats["cycles"],
            "status": log.status if log.status == "completed" else f"stopped: {log.reason}", "records_dropped": info.get("records_dropped", 0)}


def _open_pages(live: LiveViewer, pages) -> None:
    """Wait for the URLs, open the plot page then the scene page (the viewer waits for it)."""
    ready = threading.Thread(target=live.wait_ready)
    ready.start()
    while ready.is_alive() and not live.scene_url:
        ready.join(0.05)
    if live.scene_url:
        pages[1].goto(live.plots_url)
        pages[0].goto(live.scene_url)
    ready.join()


def benchmark_live_viewer(repeats: int = 3, quick: bool = False, controller: str = "mpc+rbf",
                          seed: int = 0, browser: bool = True) -> dict:
    """Loop timing at 100 Hz over the virtual CAN bus, without and with the live viewer.

    Args:
        repeats: runs per condition (alternating off / on); ``quick``: 1.
        controller, seed: the run's controller and disturbance seed.
        browser: show both pages in headless Chromium during the runs with the viewer (when
            Chromium and Playwright are there).

    Returns:
        JSON-able: per condition ("without_viewer", "with_viewer") the median over runs of the
        period error's median, p99 and max [µs], total deadline misses and cycles, each run's
        numbers; and the ratios with / without of the median and the p99.
    """
    scenario = load_scenario("standard")
    repeats = 1 if quick else repeats
    runs = {"without_viewer": [], "with_viewer": []}
    with ExitStack() as stack:
        chromium = _browser(stack) if browser else None
        for r in range(repeats):
            order = (False, True) if r % 2 == 0 else (True, False)
            for viewer in order:
                key = "with_viewer" if viewer else "without_viewer"
                runs[key].append(_one_run(scenario, controller, seed, viewer, chromium))
    out = {"scenario": scenario.name, "controller": controller, "rate_hz": 100,
           "repeats": repeats, "browser": chromium is not None, "cpu_count": os.cpu_count(),
           "load_average_1min": os.getloadavg()[0]}
    for key, rows in runs.items():
        out[key] = {
            "period_error_median_us": float(np.median([r["period_error_median_us"] for r in rows])),
            "period_error_p99_us": float(np.median([r["period_error_p99_us"] for r in rows])),
            "period_error_max_us": float(np.max([r["period_error_max_us"] for r in rows])),
            "deadline_misses": int(sum(r["deadline_misses"] for r in rows)),
            "cycles": int(sum(r["cycles"] for r in rows)),
            "records_dropped": int(sum(r["records_dropped"] for r in rows)),
            "runs": rows}
    on, off = out["with_viewer"], out["without_viewer"]
    out["ratio_median"] = on["period_error_median_us"] / off["period_error_median_us"]
    out["ratio_p99"] = on["period_error_p99_us"] / off["period_error_p99_us"]
    return out
