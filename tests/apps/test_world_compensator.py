"""The world-compensator selection study refuses the seeds nothing may be chosen on."""

from __future__ import annotations

import pytest

from apps import world_compensator as wc

from ama_pin.core.errors import ConfigError
from ama_pin.experiment.compensators import HELD_OUT_SEEDS, MEASURED_SEEDS, SELECTION_SEEDS


def test_measured_and_held_out_seeds_are_refused():
    """A measured or held-out seed (or none) is a ConfigError on --seeds; the selection seeds pass."""
    assert wc.check_seeds([str(s) for s in SELECTION_SEEDS]) == SELECTION_SEEDS
    for bad in ([MEASURED_SEEDS[1]], [50, HELD_OUT_SEEDS[0]], []):
        with pytest.raises(ConfigError) as err:
            wc.check_seeds(bad)
        assert err.value.field == "--seeds"
    assert wc.main(["--seeds", "0"]) == 2
