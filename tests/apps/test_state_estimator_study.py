"""apps/state_estimator_study: its arguments (the study itself is the runs' code, tested there)."""

from __future__ import annotations

import pytest

from apps.state_estimator_study import main, parse_seeds
from ama_pin.core.errors import ConfigError


def test_seed_lists_and_ranges():
    assert parse_seeds("0,1,2") == [0, 1, 2]
    assert parse_seeds("50-53,7") == [50, 51, 52, 53, 7]
    with pytest.raises(ConfigError, match="--seeds"):
        parse_seeds("a-b")


def test_bad_arguments_exit_2(capsys):
    assert main(["--controllers", "lqr", "--seeds", "0"]) == 2
    assert "lqr" in capsys.readouterr().err
    assert main(["--seeds", "x"]) == 2
